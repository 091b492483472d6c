"""Bone chains: resolve a ChainSpec against an armature's hierarchy. Pure (no bpy)."""

from __future__ import annotations

import fnmatch

from .config import ChainSpec
from .errors import InputError, suggest
from .model import Skeleton


def resolve_chain(spec: ChainSpec, skeleton: Skeleton, keyed: set[str], armature: str = "") -> list[str]:
    """The chain's bones root-first.

    An explicit list is taken as written (members need not be direct parent and
    child: rigs put mechanism bones between controls). A ``root:`` walk goes down
    the hierarchy (or up from ``end:`` to ``root``), keeps bones that have keys
    and do not match ``exclude``, and passes over the rest. A walk without
    ``end`` that meets a fork with more than one keyed branch is an error that
    lists the branches.
    """
    where = spec.where
    for bone in spec.bones or (b for b in (spec.root, spec.end) if b):
        if bone not in skeleton.parents:
            raise InputError(f"no bone {bone!r} in armature {armature!r}{suggest(bone, skeleton.bones)}", where=where)
    if spec.bones:
        if len(set(spec.bones)) != len(spec.bones):
            raise InputError("a bone is listed twice in the chain", where=where)
        return list(spec.bones)

    def included(bone: str) -> bool:
        return bone in keyed and not any(fnmatch.fnmatchcase(bone, pattern) for pattern in spec.exclude)

    if spec.end:
        path = [spec.end]
        while path[-1] != spec.root:
            parent = skeleton.parents[path[-1]]
            if parent is None:
                raise InputError(f"bone {spec.end!r} is not below root {spec.root!r}", where=where)
            path.append(parent)
        bones = [b for b in reversed(path) if included(b)]
    else:
        relevant = _subtrees_with(skeleton, included)
        bones, current = [], spec.root
        while True:
            if included(current):
                bones.append(current)
            branches = [c for c in skeleton.children(current) if c in relevant]
            if not branches:
                break
            if len(branches) > 1:
                raise InputError(
                    f"the walk from {spec.root!r} forks at {current!r} into {', '.join(repr(b) for b in branches)}: "
                    "add 'end: <last bone>' to pick a branch, or list the bones",
                    where=where,
                )
            current = branches[0]
    if not bones:
        raise InputError(f"no keyed bones in the chain from {spec.root!r} (is the right action chosen?)", where=where)
    return bones


def _subtrees_with(skeleton: Skeleton, included) -> set[str]:
    """Bones whose subtree (themselves included) holds at least one included bone."""
    relevant: set[str] = set()
    for bone in skeleton.bones:
        if included(bone):
            node: str | None = bone
            while node is not None and node not in relevant:
                relevant.add(node)
                node = skeleton.parents[node]
    return relevant
