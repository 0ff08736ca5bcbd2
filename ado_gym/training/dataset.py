"""Reading a dynamics dataset written by ``ado-gym collect``, checked before any training.

``load_dataset`` returns the arrays ``collect.merge`` writes (see its docstring) after
checking that every one is there with the right dtype, a shape consistent with the
others and finite values, so ``train-models`` and ``eval-models`` fail at once with one
``ArtifactError`` naming the file instead of deep inside training.
"""

from __future__ import annotations

import os

import numpy as np

from ado_gym.artifacts import check_array, json_field, read_npz
from ado_gym.errors import ArtifactError
from ado_gym.terrain.classes import N_CLASSES

#: Told to the user whenever a dataset cannot be used.
HOW_TO_REBUILD = "record it again with `ado-gym collect --out PATH`"
SPLITS = ("train", "heldout")


def load_dataset(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The dataset's arrays, validated; ``summary`` stays the JSON string it is stored as.

    Raises:
        ArtifactError: the file is missing, a folder, truncated, bit-flipped, empty (no
            samples), lacks an array, or has arrays of inconsistent shapes, wrong dtypes,
            out-of-range indices or non-finite values.
    """
    path = os.fspath(path)
    what, fix = "dataset", HOW_TO_REBUILD
    keys = (
        "t",
        "states",
        "controls",
        "classes",
        "wheel_classes",
        "episode",
        "episode_course",
        "episode_seed",
        "course_names",
        "course_split",
        "course_heights",
        "course_labels",
        "course_origin",
        "course_resolution",
        "summary",
    )
    d = read_npz(path, what, fix, required=keys)
    if not isinstance(json_field(d, "summary", path, what, fix), dict):
        raise ArtifactError(f"dataset {path}: summary must be a JSON object; {fix}")

    def check(key, shape, kind="f", low=None):
        return check_array(d[key], key, path, what, fix, shape, kind, low=low)

    n = len(check("t", (None,)))
    if n == 0:
        raise ArtifactError(
            f"dataset {path} has no samples (were the episodes 0 s long?); {fix} and --seconds > 0"
        )
    check("states", (n, 12))
    check("controls", (n, 2))
    check("classes", (n,), "iu")
    check("wheel_classes", (n, None), "iu")
    episode = check("episode", (n,), "iu")
    ep_course = check("episode_course", (None,), "iu")
    check("episode_seed", ep_course.shape, "iu")
    courses = len(check_array(d["course_names"], "course_names", path, what, fix, (None,), "U"))
    split = check_array(d["course_split"], "course_split", path, what, fix, (courses,), "U")
    heights = check("course_heights", (courses, None, None))
    check("course_labels", heights.shape, "iu")
    check("course_origin", (courses, 2))
    check("course_resolution", (courses,), low=1e-6)
    problems = []
    if int(d["classes"].max()) >= N_CLASSES or int(d["course_labels"].max()) >= N_CLASSES:
        problems.append(f"terrain class ids must be < {N_CLASSES}")
    if int(episode.max()) >= len(ep_course):
        problems.append(
            f"episode ids reach {int(episode.max())} but {len(ep_course)} episodes are listed"
        )
    if len(ep_course) and int(ep_course.max()) >= courses:
        problems.append(
            f"episode_course reaches {int(ep_course.max())} but {courses} courses are listed"
        )
    if not set(split.tolist()) <= set(SPLITS):
        problems.append(f"course_split must hold only {SPLITS}")
    if problems:
        raise ArtifactError(f"dataset {path} is inconsistent ({'; '.join(problems)}); {fix}")
    return d
