"""The README's example runs as printed."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_example_drives_an_episode_with_a_selector(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1 and len(blocks[0].splitlines()) <= 15
    exec(compile(blocks[0], str(README), "exec"), {})
    out = capsys.readouterr().out
    # the episode ran to its end: an outcome of the env's (the default ADO may strand on v1)
    assert re.search(r"'outcome': '(success|stuck|rollover|off_map|timeout)'", out), out
    assert "'decisions'" in out
