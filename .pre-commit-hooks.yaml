# overlap's pre-commit hooks (https://pre-commit.com): refuse a commit whose .blend files are not up to date
# with the overlap config (`overlap check`: processed with it by a compatible overlap, processed channels
# unchanged since). The first argument is the config, overlap.yaml at the repository root unless `args:` says
# otherwise; pre-commit adds the staged .blend files after it. In the repository's .pre-commit-config.yaml:
#
#   - repo: <this repository's URL>
#     rev: <a release tag>
#     hooks:
#       - id: overlap-check                     # pre-commit installs overlap; bpy needs naming (and Python 3.11)
#         args: [anim/overlap.yaml]
#         language_version: python3.11
#         additional_dependencies: ["bpy==4.5.15"]
#       # or, where overlap is installed already (a studio image): - id: overlap-check-system
- id: overlap-check
  name: overlap check
  description: The staged .blend files are up to date with the overlap config.
  entry: overlap check
  language: python
  files: \.blend$
  args: [overlap.yaml]
  require_serial: true
- id: overlap-check-system
  name: overlap check (installed overlap)
  description: The staged .blend files are up to date with the overlap config, with the overlap on PATH.
  entry: overlap check
  language: system
  files: \.blend$
  args: [overlap.yaml]
  require_serial: true
