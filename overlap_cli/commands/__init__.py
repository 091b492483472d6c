"""One module per command's work, each over ``engine``: ``apply``, ``reset``, ``evaluate`` (``overlap eval``),
``inspect`` and ``check``. The CLI, its batch workers and the Blender panel call the same functions; the panel
passes ``in_memory=True`` (the file open in Blender: nothing loaded or saved)."""
