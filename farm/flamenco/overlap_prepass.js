// SPDX-License-Identifier: MIT
//
// overlap as a render-farm pre-pass: a custom Flamenco job type (Flamenco 3 job compiler script).
//
// Install: copy this file into the `scripts/` folder next to the `flamenco-manager` executable and restart the
// Manager; the job type "Overlap Pre-pass + Render" appears beside the built-in ones. Workers that run the
// overlap tasks need `overlap` (with pip bpy) installed and the task type "overlap" in their
// `flamenco-worker.yaml` (`task_types: [blender, ffmpeg, file-management, misc, overlap]`).
//
// The job runs `overlap apply CONFIG --output-dir OUT --shard I/N SHOTS...` through Flamenco's `exec`
// command, one task per shard: shard I takes every N-th shot starting at the I-th, the rule of
// `overlap apply --shard`, so the N tasks process every shot exactly once. Then one render task per shot
// renders its processed file (OUT/<stem>.overlap.blend) with Flamenco's `blender-render` command; each render
// task depends on the overlap task of its own shard, so rendering starts as soon as that shard is done.
// A failed shot fails its shard's task (overlap exits 1), and the renders of that shard wait.

const OVERLAP_TASK_TYPE = "overlap";

const JOB_TYPE = {
    label: "Overlap Pre-pass + Render",
    description: "Follow-through and overlap (overlap apply) on each shot, sharded, then render the processed files",
    settings: [
        { key: "overlap_cmd", type: "string", default: "overlap",
          description: "The overlap executable on the workers" },
        { key: "config", type: "string", subtype: "file_path", required: true,
          description: "overlap config (YAML) applied to every shot" },
        { key: "shots", type: "string", required: true,
          description: "The .blend files to process, one path per line" },
        { key: "output_dir", type: "string", subtype: "dir_path", required: true,
          description: "Where the processed .blend files and their reports go" },
        { key: "shards", type: "int32", default: 1, required: true,
          description: "Number of overlap tasks the shots are split into" },
        { key: "jobs", type: "int32", default: 1,
          description: "Blender worker processes per overlap task (overlap apply -j)" },
        { key: "frames", type: "string", required: true, default: "1-250",
          description: "Frames to render, e.g. '1-120'" },
        { key: "render_output_dir", type: "string", subtype: "dir_path", required: true,
          description: "Rendered frames go to <render_output_dir>/<shot stem>/######" },
        { key: "format", type: "string", default: "PNG", description: "Blender's render file format" },
    ],
};

// The shots of a job, in the order given (blank lines ignored).
function shotList(settings) {
    return String(settings.shots).split(/\r?\n/).map(function (s) { return s.trim(); })
        .filter(function (s) { return s.length > 0; });
}

// The 1-based shard a shot at 0-based position `position` belongs to: overlap's --shard rule.
function shardOf(position, shards) {
    return (position % shards) + 1;
}

function stemOf(file) {
    const base = path.basename(file);
    return base.toLowerCase().endsWith(".blend") ? base.slice(0, -".blend".length) : base;
}

function compileJob(job) {
    const settings = job.settings;
    const shots = shotList(settings);
    const shards = Number(settings.shards);
    if (!(shards >= 1) || Math.floor(shards) !== shards) {
        throw `shards must be a whole number of at least 1, not ${settings.shards}`;
    }
    if (shots.length === 0) {
        throw "shots: no .blend file given";
    }
    const stems = {};
    for (const shot of shots) {
        const stem = stemOf(shot);
        if (stems[stem]) {
            throw `shots: ${stems[stem]} and ${shot} would both write ${stem}.overlap.blend`;
        }
        stems[stem] = shot;
    }
    print(`overlap pre-pass: ${shots.length} shots in ${shards} shard(s)`);

    const overlapTasks = [];
    for (let index = 1; index <= shards; index++) {
        const task = author.Task(`overlap-${index}-of-${shards}`, OVERLAP_TASK_TYPE);
        // The worker's `exec` command takes `exe` (one executable, required) and `args` (a list of strings):
        // Flamenco's internal/worker/command_exec.go, cmdExecParams. Its docs' table calls the first `exec`.
        task.addCommand(author.Command("exec", {
            exe: settings.overlap_cmd,
            args: ["apply", settings.config, "--output-dir", settings.output_dir, "--shard", `${index}/${shards}`,
                   "--jobs", String(settings.jobs || 1)].concat(shots),
        }));
        job.addTask(task);
        overlapTasks.push(task);
    }

    shots.forEach(function (shot, position) {
        const stem = stemOf(shot);
        const task = author.Task(`render-${stem}`, "blender");
        task.addCommand(author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderargs}",
            argsBefore: [],
            blendfile: path.join(settings.output_dir, `${stem}.overlap.blend`),
            args: [
                "--render-output", path.join(settings.render_output_dir, stem, "######"),
                "--render-format", settings.format || "PNG",
                "--render-frame", String(settings.frames).split("-").join(".."),  // Blender's range notation
            ],
        }));
        task.addDependency(overlapTasks[shardOf(position, shards) - 1]);
        job.addTask(task);
    });
}
