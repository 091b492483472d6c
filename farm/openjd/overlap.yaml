# overlap as a farm pre-pass, in Open Job Description (the job format of AWS Deadline Cloud).
#
#   openjd check farm/openjd/overlap.yaml
#   openjd run farm/openjd/overlap.yaml \
#     -p Config=/show/cfg/tail.yaml -p InputList=/show/shots.txt -p OutputDir=/show/out -p Shards=4
#
# runs the whole job: the Overlap tasks, then Render. `--step Overlap` runs the pre-pass alone; `--step Render`
# alone runs only the Render placeholder, which then finds nothing processed and fails (exit 1): add
# `--run-dependencies` to run Overlap before it.
#
# Paths: the Config, InputList and OutputDir values may be relative to where `openjd run` is started (openjd
# makes them absolute), but the lines of InputList are read by the task, whose working directory is OpenJD's
# session folder (a new temporary folder): a relative line resolves against that folder, not against yours or
# InputList's, and is "file not found". Write InputList with absolute paths (`find "$PWD/shots" -name '*.blend'`).
#
# Step "Overlap" has one task per shard: task I runs `overlap apply ... --shard I/Shards`, which processes
# every Shards-th line of InputList starting at line I, so the tasks split the list with no coordination and
# every shot is processed exactly once. A task fails (exit code 1) when one of its shots failed; each shot's
# line ("ok  IN -> OUT ..." / "failed  IN: error") is in the task log as soon as it finishes.
# Step "Render" depends on "Overlap": it is where a studio's render step goes (replace its script). As shipped
# it only lists the processed files it would render and fails if one is missing.
# The worker needs `overlap` (with pip bpy) on PATH and POSIX sh for the Render placeholder.
specificationVersion: jobtemplate-2023-09
name: overlap pre-pass
description: Follow-through and overlap on every listed shot (overlap apply, sharded), then the render step.
parameterDefinitions:
  - name: Config
    type: PATH
    objectType: FILE
    dataFlow: IN
    description: The overlap config (YAML) applied to every shot.
  - name: InputList
    type: PATH
    objectType: FILE
    dataFlow: IN
    description: A text file with one .blend per line, absolute paths (a relative line resolves against the task's working directory, OpenJD's session folder).
  - name: OutputDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: OUT
    description: Where the processed .blend files and their reports go (<stem>.overlap.blend, <stem>.overlap.report.json).
  - name: Shards
    type: INT
    default: 1
    minValue: 1
    description: Number of Overlap tasks the list is split into (each runs on its own worker).
  - name: Jobs
    type: INT
    default: 1
    minValue: 1
    description: Blender worker processes per task (overlap apply -j).
steps:
  - name: Overlap
    parameterSpace:
      taskParameterDefinitions:
        - name: Shard
          type: INT
          range: "1-{{Param.Shards}}"
    script:
      actions:
        onRun:
          command: overlap
          args:
            - apply
            - "{{Param.Config}}"
            - --inputs-from
            - "{{Param.InputList}}"
            - --output-dir
            - "{{Param.OutputDir}}"
            - --shard
            - "{{Task.Param.Shard}}/{{Param.Shards}}"
            - --jobs
            - "{{Param.Jobs}}"
  - name: Render
    dependencies:
      - dependsOn: Overlap
    script:
      actions:
        onRun:
          command: sh
          args: ["{{Task.File.Render}}", "{{Param.InputList}}", "{{Param.OutputDir}}"]
      embeddedFiles:
        - name: Render
          type: TEXT
          data: |
            # Placeholder for the studio's render step: replace this script (or the step) with the render.
            # It names each processed file it would render and fails if one is missing.
            list="$1"; out="$2"; missing=0
            while IFS= read -r blend || [ -n "$blend" ]; do
              [ -n "$blend" ] || continue
              stem=$(basename "$blend" .blend)
              if [ -f "$out/$stem.overlap.blend" ]; then
                echo "render: $out/$stem.overlap.blend"
              else
                echo "render: missing $out/$stem.overlap.blend" >&2; missing=1
              fi
            done < "$list"
            exit "$missing"
