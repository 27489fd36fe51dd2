// SPDX-License-Identifier: MIT
// screenlit batch CAPTURE... --out DIR [--local N | --slurm …] [fit options]   (docs/cluster.md)
// screenlit batch --status DIR [--json]
#include <signal.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "command.h"
#include "fit_args.h"
#include "jobs.h"
#include "screenlit/batch.h"
#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct BatchArgs {
    std::vector<std::string> captures;
    std::string out, status_dir;
    FitArgs fit;
    RunnerArgs run;
    bool force = false, json = false, worker = false;
};

// DIR/.batch/state.json: every capture the folder's batches named (name → manifest) and the
// scheduler job of its last submission (name → "slurm:A_T").
struct BatchState {
    std::map<std::string, std::string> manifest, job;
};

std::string StatePath(const std::string& dir) { return (fs::path(dir) / ".batch" / "state.json").string(); }

BatchState ReadState(const std::string& dir) {
    BatchState s;
    std::ifstream in(StatePath(dir));
    if (!in)
        return s;
    json j;
    try {
        in >> j;
        for (auto& [k, v] : j.at("manifest").items())
            s.manifest[k] = v.get<std::string>();
        for (auto& [k, v] : j.at("job").items())
            s.job[k] = v.get<std::string>();
    } catch (const std::exception& e) {
        throw Error(StatePath(dir) + ": damaged (" + e.what() + ")");
    }
    return s;
}

void WriteState(const std::string& dir, const BatchState& s) {
    fs::create_directories(fs::path(dir) / ".batch");
    WriteTextFile(StatePath(dir), json{{"manifest", s.manifest}, {"job", s.job}}.dump(1) + "\n");
}

std::string Record(const std::string& dir, const std::string& name) { return (fs::path(dir) / (name + ".json")).string(); }
std::string Output(const std::string& dir, const std::string& name) { return (fs::path(dir) / (name + ".rexr")).string(); }

// A local job's process, if it still runs on this machine ("local:PID@HOST").
bool LocalAlive(const std::string& job) {
    const size_t at = job.find('@');
    if (job.rfind("local:", 0) != 0 || at == std::string::npos)
        return false;
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    if (job.substr(at + 1) != host)
        return false;
    const pid_t pid = pid_t(std::atol(job.substr(6, at - 6).c_str()));
    return pid > 0 && kill(pid, 0) == 0;
}

struct Row {
    std::string name, status, scheduler, reason;
    BatchRecord rec;
    bool has_rec = false;
};

bool Ended(const std::string& state) {
    return !state.empty() && state != "PENDING" && state != "RUNNING" && state != "CONFIGURING" &&
           state != "COMPLETING" && state != "REQUEUED" && state != "RESIZING" && state != "SUSPENDED";
}

// Every capture of the folder as the records and the scheduler tell it.
std::vector<Row> Survey(const std::string& dir) {
    const BatchState st = ReadState(dir);
    std::set<std::string> names;
    for (const auto& m : st.manifest)
        names.insert(m.first);
    std::vector<std::string> ids;
    for (const auto& j : st.job)
        if (j.second.rfind("slurm:", 0) == 0)
            ids.push_back(j.second.substr(6, j.second.find('_') - 6));
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    std::map<std::string, SchedulerState> sched;
    for (const SchedulerState& s : SlurmStates(ids))
        sched[s.id] = s;
    std::vector<Row> rows;
    for (const std::string& n : names) {
        Row r;
        r.name = n;
        r.has_rec = ReadBatchRecord(Record(dir, n), r.rec);
        const auto jit = st.job.find(n);
        std::string sid = jit == st.job.end() ? "" : jit->second;
        if (r.has_rec && !r.rec.job.empty() && r.rec.job.rfind("slurm:", 0) == 0)
            sid = r.rec.job;
        if (sid.rfind("slurm:", 0) == 0) {
            const std::string id = sid.substr(6);
            auto s = sched.find(id);
            if (s == sched.end()) {  // a pending array's tasks are listed together: "A_[2-5%2]"
                for (const auto& [k, v] : sched)
                    if (k.rfind(id.substr(0, id.find('_')) + "_[", 0) == 0 && v.state == "PENDING")
                        s = sched.find(k);
            }
            r.scheduler = id + (s == sched.end() ? " (gone)" : " " + s->second.state);
            if (s != sched.end() && s->second.state == "PENDING" && !s->second.reason.empty() && s->second.reason != "None")
                r.scheduler += " (" + s->second.reason + ")";
            const std::string state = s == sched.end() ? "" : s->second.state;
            if (r.has_rec && r.rec.status != "running") {
                r.status = r.rec.status;
                r.reason = r.rec.reason;
            } else if (r.has_rec) {
                if (state == "RUNNING" || state == "COMPLETING")
                    r.status = "running";
                else {
                    r.status = "failed";
                    r.reason = "killed: the job ended without finishing" + (state.empty() ? "" : " (" + state + ")");
                }
            } else if (state == "PENDING" || state == "RUNNING" || state == "CONFIGURING") {
                r.status = state == "PENDING" ? "pending" : "running";
            } else {
                r.status = "failed";
                r.reason = Ended(state) ? "the job ended before it started the fit (" + state + ")" : "never ran";
            }
        } else {
            r.scheduler = sid.empty() ? "-" : sid;
            if (!r.has_rec) {
                r.status = "pending";
                r.reason = "not run yet";
            } else if (r.rec.status == "running" && !LocalAlive(r.rec.job)) {
                r.status = "failed";
                r.reason = "killed: the job ended without finishing";
            } else {
                r.status = r.rec.status;
                r.reason = r.rec.reason;
            }
        }
        rows.push_back(r);
    }
    return rows;
}

// The table (or JSON) of the folder's captures, or of `only` when given; 0 when all are done.
int PrintStatus(const std::string& dir, bool as_json, const std::set<std::string>& only = {}) {
    if (!fs::is_directory(dir))
        throw Error(dir + ": no such folder");
    if (!fs::exists(StatePath(dir)))
        throw Error(dir + ": not a batch folder (no .batch/state.json)");
    std::vector<Row> rows;
    for (Row& r : Survey(dir))
        if (only.empty() || only.count(r.name))
            rows.push_back(std::move(r));
    std::map<std::string, int> count;
    for (const Row& r : rows)
        ++count[r.status];
    if (as_json) {
        json a = json::array();
        for (const Row& r : rows)
            a.push_back({{"name", r.name},
                         {"status", r.status},
                         {"reason", r.reason},
                         {"scheduler", r.scheduler},
                         {"wallSeconds", r.rec.wall_s},
                         {"peakRssMiB", r.rec.peak_rss_mib},
                         {"fitRMSE", r.rec.fit_rmse},
                         {"bytes", r.rec.bytes},
                         {"output", r.has_rec ? r.rec.output : Output(dir, r.name)}});
        std::printf("%s\n", json{{"captures", a}, {"counts", count}}.dump(1).c_str());
    } else {
        std::printf("%-24s %-8s %-22s %8s %8s %7s %9s  %s\n", "capture", "status", "scheduler", "wall s", "RSS MiB",
                    "RMSE", "size MiB", "reason");
        for (const Row& r : rows) {
            const bool done = r.status == "done";
            std::printf("%-24s %-8s %-22s %8.1f %8.0f %7.3f %9.2f  %s\n", r.name.c_str(), r.status.c_str(),
                        r.scheduler.c_str(), r.rec.wall_s, r.rec.peak_rss_mib, done ? r.rec.fit_rmse : 0.0,
                        done ? double(r.rec.bytes) / (1 << 20) : 0.0, r.reason.c_str());
        }
        std::printf("%zu captures: %d done, %d failed, %d running, %d pending\n", rows.size(), count["done"],
                    count["failed"], count["running"], count["pending"]);
    }
    return count["done"] == int(rows.size()) ? 0 : 1;
}

int RunBatch(const BatchArgs& a) {
    if (a.worker)
        return RunJobWorker();
    if (!a.status_dir.empty())
        return PrintStatus(a.status_dir, a.json);
    if (a.out.empty())
        throw UsageError("batch: --out DIR is required (or --status DIR)");
    if (a.captures.empty())
        throw UsageError("batch: no captures given");
    const std::vector<BatchCapture> caps = ResolveCaptures(a.captures);
    const std::string dir = fs::absolute(a.out).lexically_normal().string();
    std::error_code ec;
    // Never write into a folder of someone else's files: a new or empty folder, or a batch's.
    if (fs::is_directory(dir, ec) && !fs::is_empty(dir, ec) && !fs::exists(StatePath(dir), ec))
        throw Error(dir + ": holds files that are not a screenlit batch's (no .batch/state.json): give a new or empty "
                          "folder");
    if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
        throw Error(dir + ": not a folder");
    if (a.run.slurm)
        CheckSlurmReachable();  // before anything is written
    fs::create_directories(fs::path(dir) / "logs");
    BatchState st = ReadState(dir);
    for (const BatchCapture& c : caps) {
        auto [it, fresh] = st.manifest.emplace(c.name, c.manifest);
        if (!fresh && it->second != c.manifest)
            throw Error(c.manifest + ": " + dir + " already holds a capture named '" + c.name + "' from " + it->second);
    }
    WriteState(dir, st);
    const std::string options_hash = FitOptionsHash(a.fit);
    const int workers = a.run.slurm ? 0 : std::max(1, a.run.local);
    const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
    const int threads = a.fit.threads > 0 ? a.fit.threads : a.run.slurm ? a.run.job_cpus : std::max(1, cores / workers);
    std::vector<Job> jobs;
    std::vector<std::string> names;
    size_t mem = 512, skipped = 0, refused = 0, running = 0, stale = 0;
    const std::vector<Row> before = Survey(dir);
    std::map<std::string, Row> prev;
    for (const Row& r : before)
        prev[r.name] = r;
    for (const BatchCapture& c : caps) {
        const std::string out = Output(dir, c.name), rec_path = Record(dir, c.name);
        const Row& p = prev[c.name];
        if (p.status == "running" || (p.status == "pending" && p.scheduler.find("PENDING") != std::string::npos)) {
            std::printf("%s: still %s (%s): not submitted again\n", c.name.c_str(), p.status.c_str(),
                        p.scheduler.c_str());
            ++running;
            continue;
        }
        std::string hash;
        size_t m = 512;
        try {
            const LightSet set = ReadLightSet(c.manifest);
            hash = InputsHash(set);
            int W = 0, H = 0;
            PhotoSize(set, W, H);
            m = JobMemMiB(W, H, set.lights.size());
        } catch (const Error& e) {
            hash.clear();  // the job reports it in its record
        }
        const bool exists = fs::exists(out, ec);
        if (exists && !a.force) {
            const bool ours = p.has_rec && p.rec.status == "done";
            if (ours && p.rec.inputs_hash == hash && p.rec.options_hash == options_hash) {
                ++skipped;
                continue;
            }
            if (!ours) {  // not a record of ours says what it is: someone else's file
                std::printf("%s: %s exists without a record of its fit: kept (--force to replace it)\n",
                            c.name.c_str(), out.c_str());
                ++refused;
                continue;
            }
            std::printf("%s: %s changed since %s.rexr was fitted: refitting\n", c.name.c_str(),
                        p.rec.inputs_hash != hash ? "its photos or manifest" : "the fit options", c.name.c_str());
            ++stale;
        }
        mem = std::max(mem, m);
        std::vector<std::string> argv = {SelfExe(), "fit", c.manifest, "-o", out};
        for (const std::string& s : FitArgv(a.fit))
            argv.push_back(s);
        argv.insert(argv.end(), {"--threads", std::to_string(threads), "--record", rec_path});
        if (exists)
            argv.push_back("--force");  // stale (said above) or --force
        jobs.push_back(Job{c.name, argv, (fs::path(dir) / "logs" / (c.name + ".log")).string()});
        names.push_back(c.name);
    }
    const std::string changed = stale ? " (" + std::to_string(stale) + " of them changed since fitted)" : "";
    std::printf("batch: %zu captures: %zu to fit%s, %zu already done, %zu running or pending, %zu kept\n", caps.size(),
                jobs.size(), changed.c_str(), skipped, running, refused);
    std::fflush(stdout);
    if (!jobs.empty()) {
        if (a.run.slurm) {
            const std::string id = SubmitSlurm(jobs, a.run, (fs::path(dir) / ".batch").string(), "batch", mem);
            for (size_t i = 0; i < names.size(); ++i)
                st.job[names[i]] = "slurm:" + id + "_" + std::to_string(i);
            WriteState(dir, st);
            std::printf("submitted job array %s (%zu tasks, %zu MiB each); screenlit batch --status %s\n", id.c_str(),
                        jobs.size(), mem, dir.c_str());
            std::fflush(stdout);
            if (!a.run.wait)
                return 0;
            SlurmWait({id}, "batch", jobs.size(), [&] {
                size_t n = 0;
                BatchRecord r;
                for (const std::string& nm : names)
                    n += ReadBatchRecord(Record(dir, nm), r) && r.status != "running" ? 1 : 0;
                return n;
            });
        } else {
            for (const std::string& n : names)
                st.job[n] = "local";
            WriteState(dir, st);
            RunLocal(jobs, workers, "batch");
        }
    } else if (a.run.slurm && !a.run.wait) {
        return refused ? 1 : 0;
    }
    std::set<std::string> these;
    for (const BatchCapture& c : caps)
        these.insert(c.name);
    const int rc = PrintStatus(dir, a.json, these);
    return rc != 0 || refused ? 1 : 0;
}

}  // namespace

RunFn SetupBatch(CLI::App& cmd) {
    auto a = std::make_shared<BatchArgs>();
    cmd.add_option("captures", a->captures,
                   "capture.json or .lp files, folders holding one, or @LIST (a file naming one per line)");
    cmd.add_option("--out", a->out, "the folder of the outputs: NAME.rexr, NAME.json (the record), logs/NAME.log");
    cmd.add_option("--status", a->status_dir, "summarise the batch folder DIR: done, failed (why), running, pending");
    cmd.add_flag("--json", a->json, "the summary as JSON");
    cmd.add_flag("--force", a->force, "refit captures whose output exists");
    AddFitOptions(cmd, a->fit);
    AddRunnerOptions(cmd, a->run, true);
    cmd.add_flag("--worker", a->worker, "run jobs read from stdin (what --local starts)")->group("");
    return [a] { return RunBatch(*a); };
}

}  // namespace screenlit::cli
