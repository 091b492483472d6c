import pytest

from overlap_cli.chains import resolve_chain
from overlap_cli.config import ChainSpec
from overlap_cli.errors import InputError
from overlap_cli.model import Skeleton

# spine > spine.001 > MCH-neck > neck > head ; spine.001 also forks to shoulder.L > arm.L
PARENTS = {"spine": None, "spine.001": "spine", "MCH-neck": "spine.001", "neck": "MCH-neck", "head": "neck",
           "shoulder.L": "spine.001", "arm.L": "shoulder.L", "DEF-head": "head"}
SKELETON = Skeleton(tuple(PARENTS), PARENTS)
KEYED = {"spine", "spine.001", "neck", "head", "shoulder.L", "arm.L", "DEF-head"}


def test_explicit_list_taken_as_written():
    assert resolve_chain(ChainSpec("c", bones=("spine", "neck")), SKELETON, KEYED) == ["spine", "neck"]


def test_missing_bone_suggests():
    with pytest.raises(InputError, match=r"no bone 'nek' in armature '' \(did you mean 'neck'"):
        resolve_chain(ChainSpec("c", bones=("spine", "nek")), SKELETON, KEYED)


def test_walk_stops_at_fork_listing_branches():
    with pytest.raises(InputError, match=r"forks at 'spine.001' into 'MCH-neck', 'shoulder.L'"):
        resolve_chain(ChainSpec("c", root="spine"), SKELETON, KEYED)


def test_walk_to_end_passes_over_unkeyed_and_excluded():
    spec = ChainSpec("c", root="spine", end="DEF-head", exclude=("DEF-*",))
    assert resolve_chain(spec, SKELETON, KEYED) == ["spine", "spine.001", "neck", "head"]


def test_walk_down_ignores_branches_without_keys():
    keyed = KEYED - {"shoulder.L", "arm.L"}
    spec = ChainSpec("c", root="spine", exclude=("DEF-*",))
    assert resolve_chain(spec, SKELETON, keyed) == ["spine", "spine.001", "neck", "head"]


def test_end_not_below_root():
    with pytest.raises(InputError, match="not below root"):
        resolve_chain(ChainSpec("c", root="neck", end="arm.L"), SKELETON, KEYED)


def test_unbranched_runs():
    runs = SKELETON.unbranched_runs()
    assert ["MCH-neck", "neck", "head", "DEF-head"] in runs
    assert ["shoulder.L", "arm.L"] in runs
