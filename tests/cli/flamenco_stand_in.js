// A small stand-in for Flamenco's job compiler runtime, to run farm/flamenco/overlap_prepass.js under Node.
//
// No Flamenco Manager can be installed here, so this is NOT Flamenco: it provides only the globals that
// Flamenco documents for job compiler scripts (flamenco.blender.org, "Job Types" and "List of Commands"):
//   author.Task(name, type) -> a task with addCommand(command) and addDependency(task)
//   author.Command(name, parameters)
//   job.settings (the submitted settings, with the JOB_TYPE defaults filled in), job.addTask(task)
//   print(...), and the path module (join, basename, dirname, stem) with POSIX paths.
// It runs the real script in a fresh V8 context holding nothing else, calls compileJob(job) as the Manager
// does, and prints the compiled job (tasks, their commands and dependencies) as one JSON object on stdout.
// A compile error (a thrown message) is printed on stderr with exit code 1.
//
//   node flamenco_stand_in.js SCRIPT.js '{"config": "...", ...}'

"use strict";
const fs = require("fs");
const vm = require("vm");
const posix = require("path").posix;

const [scriptPath, settingsJson] = process.argv.slice(2);
const logs = [];
const tasks = [];

class Task {
    constructor(name, type) {
        if (typeof name !== "string" || !name) throw new Error("author.Task needs a name");
        this.name = name;
        this.type = type;
        this.commands = [];
        this.dependencies = [];
    }
    addCommand(command) {
        if (!command || typeof command.name !== "string") throw new Error(`task ${this.name}: not a command`);
        this.commands.push(command);
    }
    addDependency(task) {
        if (!(task instanceof Task)) throw new Error(`task ${this.name}: a dependency must be a task`);
        this.dependencies.push(task);
    }
}

const context = vm.createContext({
    author: {
        Task: (name, type) => new Task(name, type),
        Command: (name, parameters) => ({ name, parameters }),
    },
    print: (...parts) => logs.push(parts.map(String).join(" ")),
    path: {
        join: posix.join,
        basename: posix.basename,
        dirname: posix.dirname,
        stem: (p) => posix.basename(p, posix.extname(p)),
    },
});

const source = fs.readFileSync(scriptPath, "utf8");
// JOB_TYPE is a top-level const: hand it back out of the script's scope with compileJob.
const { JOB_TYPE, compileJob } = vm.runInContext(`${source}\n;({ JOB_TYPE, compileJob })`, context,
                                                 { filename: scriptPath });

const given = JSON.parse(settingsJson);
const settings = {};
for (const setting of JOB_TYPE.settings) {
    if (setting.key in given) settings[setting.key] = given[setting.key];
    else if ("default" in setting) settings[setting.key] = setting.default;
    else if (setting.required) {
        process.stderr.write(`setting ${setting.key} is required\n`);
        process.exit(2);
    }
}
const job = {
    name: "test job",
    settings,
    addTask(task) {
        if (!(task instanceof Task)) throw new Error("job.addTask needs a task");
        tasks.push(task);
    },
};

try {
    compileJob(job);
} catch (error) {
    process.stderr.write(`compile error: ${error instanceof Error ? error.message : error}\n`);
    process.exit(1);
}
for (const task of tasks) {
    for (const dependency of task.dependencies) {
        if (!tasks.includes(dependency)) throw new Error(`task ${task.name} depends on ${dependency.name}, not in the job`);
    }
}
process.stdout.write(JSON.stringify({
    label: JOB_TYPE.label,
    settings: JOB_TYPE.settings.map((s) => s.key),
    log: logs,
    tasks: tasks.map((t) => ({
        name: t.name, type: t.type, commands: t.commands, dependencies: t.dependencies.map((d) => d.name),
    })),
}) + "\n");
