# overlap as a farm pre-pass, in Open Job Description (the job format of AWS Deadline Cloud).
#
#   openjd check farm/openjd/overlap.yaml
#   openjd run farm/openjd/overlap.yaml --step Render \
#     -p Config=/show/cfg/tail.yaml -p InputList=/show/shots.txt -p OutputDir=/show/out -p Shards=4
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
    description: A text file with one .blend per line (absolute paths, or relative to the task's working directory).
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
