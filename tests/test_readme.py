"""The README's example runs as printed."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_example_drives_an_episode_with_a_selector(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1 and len(blocks[0].splitlines()) <= 15
    exec(compile(blocks[0], str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "'outcome': 'success'" in out and "'decisions'" in out
