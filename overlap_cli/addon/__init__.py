"""The Blender extension over the CLI's engine: the sidebar panel, the operators and ``blender -c overlap``.

``register``/``unregister`` are the extension's (its root ``__init__.py`` imports them, extension/). The modules
that use bpy are imported by ``register``, so that this package and its pure part (``configs``) import without
Blender; no pure module imports this package.
"""

_registered: list = []


def register() -> None:
    import bpy

    from . import command, operators, panel, props

    for cls in (*props.CLASSES, *operators.CLASSES, *panel.CLASSES):
        bpy.utils.register_class(cls)
        _registered.append(cls)
    bpy.types.Scene.overlap = bpy.props.PointerProperty(type=props.OVERLAP_PG_settings)
    bpy.types.WindowManager.overlap_results = bpy.props.PointerProperty(type=props.OVERLAP_PG_results)
    command.register()


def unregister() -> None:
    import bpy

    from . import command

    command.unregister()
    for owner, name in ((bpy.types.WindowManager, "overlap_results"), (bpy.types.Scene, "overlap")):
        if hasattr(owner, name):
            delattr(owner, name)
    while _registered:
        bpy.utils.unregister_class(_registered.pop())
