"""Every difference between Blender versions, in one place. Branches on features, not version strings.

- Blender <= 4.3: an Action holds ``fcurves`` directly.
- Blender >= 4.4: actions are layered; F-Curves live in a channelbag per slot
  (layers -> strips -> channelbags). 4.4/4.5 still offer ``Action.fcurves`` as a
  proxy for the first slot; 5.0 removed it.
- Blender >= 5.0: a bone's selection is on the pose bone (``selected_bones``).
"""

from __future__ import annotations

import bpy

LAYERED = "slots" in bpy.types.Action.bl_rna.properties


def assigned_slot(anim_data):
    """The action slot an AnimData plays, or None on Blender without slots."""
    return getattr(anim_data, "action_slot", None) if LAYERED else None


def slot_identifier(slot) -> str | None:
    return slot.identifier if slot is not None else None


def action_slots(action) -> list[str]:
    return [s.identifier for s in action.slots] if LAYERED else []


def find_slot(action, identifier: str | None):
    """The slot of ``action`` named ``identifier`` (None on Blender without slots).

    ``identifier`` None is a record made on Blender without slots (<= 4.3: overlap stored no slot), read on
    Blender >= 4.4, which gave the action a slot when it loaded the file: that slot (``legacy_slot``). A slot of
    no ID type (``XX...``: what loading gives a legacy action nothing ever played) takes the type's prefix of the
    first ID it is assigned to: an ``XX`` identifier also finds the slot it became.
    """
    if not LAYERED:
        return None
    if identifier is None:
        return legacy_slot(action)
    found = next((s for s in action.slots if s.identifier == identifier), None)
    if found is None and identifier.startswith("XX"):  # a slot of no ID type, since bound to one (its prefix changed)
        found = next((s for s in action.slots if s.identifier[2:] == identifier[2:]), None)
    return found


def legacy_slot(action):
    """The slot that stands for an action of Blender <= 4.3 (one set of F-Curves, no slots) on Blender >= 4.4:
    its only slot (what loading a legacy action makes), else the one every object playing it is assigned; None
    when that is not one slot."""
    if not LAYERED:
        return None
    if len(action.slots) == 1:
        return action.slots[0]
    played = {id(anim.action_slot): anim.action_slot for obj in bpy.data.objects
              if (anim := obj.animation_data) is not None and anim.action == action and anim.action_slot is not None}
    return next(iter(played.values())) if len(played) == 1 else None


def same_slot(action, recorded: str | None, slot) -> bool:
    """Whether the slot identifier ``recorded`` (as a backup stored it, by any Blender version: None before
    slots) names ``slot`` of ``action`` here."""
    if not LAYERED:
        return recorded is None
    found = find_slot(action, recorded)
    return found is not None and slot is not None and found.identifier == slot.identifier


def _channelbag(action, slot, create: bool):
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    if not create:
        return None
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbags.new(slot)


def action_fcurves(action, slot=None):
    """The F-Curves the given slot of ``action`` animates (an empty list when it has none)."""
    if not LAYERED:
        return action.fcurves
    if slot is None:
        slot = action.slots[0] if len(action.slots) else None
    if slot is None:
        return []
    bag = _channelbag(action, slot, create=False)
    return bag.fcurves if bag is not None else []


def new_fcurve(action, slot, data_path: str, index: int, group: str):
    """A new F-Curve on ``slot`` of ``action`` (its channelbag made when missing), in the channel group ``group``."""
    if not LAYERED:
        return action.fcurves.new(data_path, index=index, action_group=group)
    bag = _channelbag(action, slot, create=True)
    fcurve = bag.fcurves.new(data_path, index=index)
    fcurve.group = bag.groups.get(group) or bag.groups.new(group)
    return fcurve


def channel_groups(action, slot) -> set[str]:
    """Names of the channel groups on ``slot`` of ``action``."""
    owner = action if not LAYERED else _channelbag(action, slot, create=False)
    return {g.name for g in owner.groups} if owner is not None else set()


def remove_fcurves(action, slot, fcurves: list, drop_groups: frozenset[str] = frozenset()) -> None:
    """Delete ``fcurves`` from ``slot`` of ``action``, and each emptied group named in ``drop_groups``."""
    owner = action if not LAYERED else _channelbag(action, slot, create=False)
    emptied = set()
    for fcurve in fcurves:
        if drop_groups and fcurve.group is not None and fcurve.group.name in drop_groups:
            emptied.add(fcurve.group.name)
        owner.fcurves.remove(fcurve)
    for name in emptied:
        group = owner.groups.get(name)
        if group is not None and not len(group.channels):  # newer Blender drops an emptied group by itself
            owner.groups.remove(group)


def delete_id_property(owner, name: str) -> None:
    """Delete the ID property ``name`` of ``owner`` (an ID), and the copy of it Blender >= 5.0 may hold apart.

    Blender 5.0 keeps the data of ``bpy.props`` properties apart from custom properties (the "system
    properties"), and when it loads a file saved by an earlier version it puts a copy of every custom property
    there too. That copy is not reached by ``owner[name]``, but an ID it points at (overlap's originals) keeps a
    user through it and stays in the file: so it goes too (``bl_system_properties_get``: the only access there
    is; a Blender that refuses the deletion keeps the copy, harmless but for the file size).
    """
    if name in owner.keys():
        del owner[name]
    system = getattr(owner, "bl_system_properties_get", None)  # Blender >= 5.0
    if system is None:
        return
    try:
        props = system()
        if props is not None and name in props.keys():
            del props[name]
    except (TypeError, KeyError, AttributeError, RuntimeError):
        pass


def new_scratch_fcurves(name: str):
    """A fresh action to hold temporary F-Curves, and its F-Curve collection (has ``new(data_path, index=)``)."""
    action = bpy.data.actions.new(name)
    if not LAYERED:
        return action, action.fcurves
    slot = action.slots.new(id_type="OBJECT", name="scratch")
    return action, _channelbag(action, slot, create=True).fcurves


def assign_action(obj, action, slot_identifier_: str | None = None) -> None:
    """Make ``obj`` play ``action`` (and the named slot, when the version has slots)."""
    if obj.animation_data is None:
        obj.animation_data_create()
    obj.animation_data.action = action
    if LAYERED:
        slot = find_slot(action, slot_identifier_) if slot_identifier_ else None
        if slot is None and len(action.slots):
            slot = next((s for s in action.slots if s.target_id_type == "OBJECT"), action.slots[0])
        if slot is not None:
            obj.animation_data.action_slot = slot



def selected_bones(ob) -> list[str]:
    """The selected bones of armature object ``ob``, in the armature's order (Blender >= 5.0 keeps the selection on
    the pose bone, older ones on the bone)."""
    if "select" in bpy.types.PoseBone.bl_rna.properties:
        return [pb.name for pb in ob.pose.bones if pb.select]
    return [b.name for b in ob.data.bones if b.select]


class ChannelWriter:
    """Creates grouped F-Curves on the slot ``obj`` plays: ``action.fcurves`` or the slot's channelbag."""

    def __init__(self, obj, action):
        assign_action(obj, action)
        self.slot = None
        if LAYERED:
            self.slot = obj.animation_data.action_slot
            if self.slot is None:
                self.slot = action.slots.new(id_type="OBJECT", name=obj.name)
                obj.animation_data.action_slot = self.slot
        self.action = action

    def new(self, data_path: str, index: int, group: str):
        return new_fcurve(self.action, self.slot, data_path, index, group)


def all_fcurves(action) -> list:
    """Every F-Curve of ``action`` (all slots), in a fixed order that ``action.copy()`` keeps."""
    if not LAYERED:
        return list(action.fcurves)
    return [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags for fc in bag.fcurves]
