// SPDX-License-Identifier: MIT
// Running screenlit jobs here or on Slurm (jobs.h).
#include "jobs.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <functional>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>
#include <iostream>

#include <nlohmann/json.hpp>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/error.h"

extern char** environ;

namespace screenlit::cli {

namespace fs = std::filesystem;

namespace {

std::vector<char*> CArgv(const std::vector<std::string>& argv) {
    std::vector<char*> v;
    for (const std::string& s : argv)
        v.push_back(const_cast<char*>(s.c_str()));
    v.push_back(nullptr);
    return v;
}

int ExitStatus(int status) {
    if (WIFEXITED(status))
        return WEXITSTATUS(status);
    if (WIFSIGNALED(status))
        return 128 + WTERMSIG(status);
    return 1;
}

// Single-quoted for sh: ' becomes '\''.
std::string ShellQuote(const std::string& s) {
    std::string q = "'";
    for (char c : s)
        q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

std::vector<std::string> Lines(const std::string& s) {
    std::vector<std::string> v;
    std::istringstream in(s);
    std::string line;
    while (std::getline(in, line))
        if (!line.empty())
            v.push_back(line);
    return v;
}

bool HaveCommand(const char* name) {
    const char* path = std::getenv("PATH");
    std::istringstream in(path ? path : "/usr/bin:/bin");
    std::string dir;
    while (std::getline(in, dir, ':'))
        if (!dir.empty() && access((dir + "/" + name).c_str(), X_OK) == 0)
            return true;
    return false;
}

volatile sig_atomic_t g_stop = 0;
void OnStop(int) { g_stop = 1; }

}  // namespace

std::string SelfExe() {
    std::error_code ec;
    const fs::path p = fs::read_symlink("/proc/self/exe", ec);
    if (ec)
        throw Error("cannot find the screenlit executable (/proc/self/exe)");
    return p.string();
}

int RunCommand(const std::vector<std::string>& argv, std::string* out, bool quiet, bool merge) {
    int fd[2] = {-1, -1};
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    if (quiet)
        posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    if (out) {
        if (pipe(fd) != 0)
            throw Error("cannot run " + argv[0] + ": no pipe");
        posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
        if (merge)
            posix_spawn_file_actions_adddup2(&fa, fd[1], 2);
        posix_spawn_file_actions_addclose(&fa, fd[0]);
        posix_spawn_file_actions_addclose(&fa, fd[1]);
    }
    pid_t pid = 0;
    std::vector<char*> args = CArgv(argv);
    const int rc = posix_spawnp(&pid, argv[0].c_str(), &fa, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (out) {
        close(fd[1]);
        if (rc == 0) {
            char buf[4096];
            ssize_t n;
            while ((n = read(fd[0], buf, sizeof buf)) > 0)
                out->append(buf, size_t(n));
        }
        close(fd[0]);
    }
    if (rc != 0)
        return 127;
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    return ExitStatus(status);
}

// ---- local jobs: N worker processes, each running jobs one after another ------------------------
//
// A worker is `screenlit batch --worker`: it reads jobs from its stdin, one JSON line each
// ({"i": index, "argv": [...], "log": path}), runs the command line in its own process
// (RunScreenlit, as `screenlit` would), its output appended to the job's log, and answers
// "index status" on its stdout. One process per worker slot, not per job: starting `screenlit`
// costs ~0.4 s of CPU (loading OpenImageIO's libraries), a third of a small capture's fit. A job
// that crashes its worker is reported with the signal; a new worker takes the jobs left.

int RunJobWorker() {
    signal(SIGPIPE, SIG_DFL);
    const int results = dup(1), err = dup(2);
    std::string line;
    while (std::getline(std::cin, line)) {
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(line);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "screenlit: worker: a job it cannot read: %s\n", e.what());
            return 2;
        }
        const long index = j.at("i").get<long>();
        std::vector<std::string> argv = j.at("argv").get<std::vector<std::string>>();
        const std::string log = j.at("log").get<std::string>();
        int status = 1;
        const int fd = log.empty() ? -1 : open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
            close(fd);
        }
        {
            std::vector<char*> args = CArgv(argv);
            status = RunScreenlit(int(argv.size()), args.data());
        }
        std::fflush(stdout);
        std::cout.flush();
        std::cerr.flush();
        dup2(results, 1);
        dup2(err, 2);
        const std::string answer = std::to_string(index) + " " + std::to_string(status) + "\n";
        if (write(1, answer.data(), answer.size()) != ssize_t(answer.size()))
            return 1;
    }
    return 0;
}

std::vector<int> RunLocal(const std::vector<Job>& jobs, int workers, const std::string& label) {
    std::vector<int> result(jobs.size(), -1);
    struct Worker {
        pid_t pid = -1;
        int to = -1, from = -1;
        long job = -1;
        std::string buf;
    };
    std::vector<Worker> pool(size_t(std::max(1, std::min<int>(workers, int(jobs.size())))));
    const std::string self = SelfExe();
    struct sigaction sa {}, old_int {}, old_term {}, old_pipe {};
    sa.sa_handler = OnStop;
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
    struct sigaction ign {};
    ign.sa_handler = SIG_IGN;
    sigaction(SIGPIPE, &ign, &old_pipe);  // a worker that died: its pipe's write fails, we read its end
    g_stop = 0;
    auto start = [&](Worker& w) {
        int in[2], out[2];
        if (pipe2(in, O_CLOEXEC) != 0 || pipe2(out, O_CLOEXEC) != 0)
            throw Error(label + ": cannot start a worker (no pipe)");
        posix_spawn_file_actions_t fa;
        posix_spawn_file_actions_init(&fa);
        posix_spawn_file_actions_adddup2(&fa, in[0], 0);
        posix_spawn_file_actions_adddup2(&fa, out[1], 1);
        const std::vector<std::string> argv = {self, "batch", "--worker"};
        std::vector<char*> args = CArgv(argv);
        const int rc = posix_spawn(&w.pid, self.c_str(), &fa, nullptr, args.data(), environ);
        posix_spawn_file_actions_destroy(&fa);
        close(in[0]);
        close(out[1]);
        if (rc != 0)
            throw Error(label + ": cannot start " + self);
        w.to = in[1];
        w.from = out[0];
        w.job = -1;
        w.buf.clear();
    };
    for (Worker& w : pool)
        start(w);
    size_t next = 0, finished = 0;
    ProgressBar bar(label);
    bar.Update(0, jobs.size());
    while (finished < jobs.size() && !g_stop) {
        for (Worker& w : pool)
            if (w.pid > 0 && w.job < 0 && next < jobs.size()) {
                const Job& j = jobs[next];
                if (!j.log.empty())
                    fs::create_directories(fs::path(j.log).parent_path());
                const std::string line = nlohmann::json{{"i", next}, {"argv", j.argv}, {"log", j.log}}.dump() + "\n";
                w.job = long(next++);
                if (write(w.to, line.data(), line.size()) != ssize_t(line.size())) {
                    // the worker is gone: its read end tells us below
                }
            }
        std::vector<pollfd> fds;
        for (const Worker& w : pool)
            if (w.pid > 0)
                fds.push_back(pollfd{w.from, POLLIN, 0});
        if (fds.empty())
            break;
        if (poll(fds.data(), fds.size(), -1) < 0)
            continue;  // EINTR: g_stop is looked at above
        for (Worker& w : pool) {
            if (w.pid <= 0)
                continue;
            auto f = std::find_if(fds.begin(), fds.end(), [&](const pollfd& p) { return p.fd == w.from; });
            if (f == fds.end() || !(f->revents & (POLLIN | POLLHUP | POLLERR)))
                continue;
            char buf[256];
            const ssize_t n = read(w.from, buf, sizeof buf);
            if (n > 0) {
                w.buf.append(buf, size_t(n));
                size_t eol;
                while ((eol = w.buf.find('\n')) != std::string::npos) {
                    long idx = -1;
                    int status = 1;
                    if (std::sscanf(w.buf.substr(0, eol).c_str(), "%ld %d", &idx, &status) == 2 && idx == w.job) {
                        result[size_t(idx)] = status;
                        ++finished;
                        w.job = -1;
                        bar.Update(finished, jobs.size());
                    }
                    w.buf.erase(0, eol + 1);
                }
                continue;
            }
            // The worker ended: a job it held gets its fate; a new worker takes the rest.
            int status = 0;
            while (waitpid(w.pid, &status, 0) < 0 && errno == EINTR) {
            }
            close(w.to);
            close(w.from);
            w.pid = -1;
            if (w.job >= 0) {
                result[size_t(w.job)] = WIFSIGNALED(status) ? 128 + WTERMSIG(status) : std::max(1, ExitStatus(status));
                ++finished;
                bar.Update(finished, jobs.size());
            }
            if (next < jobs.size() && !g_stop)
                start(w);
        }
    }
    for (Worker& w : pool)
        if (w.pid > 0) {
            if (g_stop)
                kill(w.pid, SIGTERM);
            close(w.to);  // EOF: the worker ends
        }
    for (Worker& w : pool)
        if (w.pid > 0) {
            int status = 0;
            while (waitpid(w.pid, &status, 0) < 0 && errno == EINTR) {
            }
            close(w.from);
        }
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
    sigaction(SIGPIPE, &old_pipe, nullptr);
    if (g_stop)
        throw Error(label + ": interrupted; " + std::to_string(finished) + " of " + std::to_string(jobs.size()) +
                    " jobs ended (run the same command again to do the rest)");
    return result;
}

namespace {

// The line of a Slurm command's answer that says what went wrong (else its last line).
std::string ErrorLine(const std::string& out) {
    const std::vector<std::string> lines = Lines(out);
    for (const std::string& l : lines)
        if (l.find("error") != std::string::npos)
            return l;
    return lines.empty() ? std::string("no message") : lines.back();
}

}  // namespace

void CheckSlurmReachable() {
    if (!HaveCommand("sbatch") || !HaveCommand("squeue"))
        throw Error("--slurm: Slurm's commands (sbatch, squeue) are not on PATH: install Slurm's client, or run the "
                    "jobs here with --local N");
    const char* conf = std::getenv("SLURM_CONF");
    std::error_code ec;
    if (conf && *conf && !fs::exists(conf, ec))  // Slurm's commands would retry it for a minute
        throw Error(std::string("--slurm: SLURM_CONF names ") + conf +
                    ", which does not exist; set it to the cluster's slurm.conf, or run the jobs here with --local N");
    std::string out;
    if (RunCommand({"squeue", "-h", "-o", "%i", "-j", "1"}, &out, false, true) != 0 &&
        out.find("Invalid job id") == std::string::npos)
        throw Error("--slurm: the Slurm controller does not answer (" + ErrorLine(out) +
                    "); check slurmctld and SLURM_CONF, or run the jobs here with --local N");
}

std::string SubmitSlurm(const std::vector<Job>& jobs, const RunnerArgs& r, const std::string& work_dir,
                        const std::string& name, size_t mem_mib, const std::string& after) {
    CheckSlurmReachable();
    if (jobs.empty())
        throw Error("--slurm: internal error: no jobs");
    fs::create_directories(fs::path(work_dir) / "logs");
    // One script per submission: task i runs job i, its output appended to the job's log.
    const std::string stamp = std::to_string(getpid()) + "-" +
                              std::to_string(std::chrono::system_clock::now().time_since_epoch().count());
    const fs::path script = fs::path(work_dir) / ("sbatch-" + name + "-" + stamp + ".sh");
    {
        std::ofstream s(script);
        s << "#!/bin/sh\n# screenlit: " << jobs.size() << " jobs (" << name << "), one per array task\n";
        s << "case \"$SLURM_ARRAY_TASK_ID\" in\n";
        for (size_t i = 0; i < jobs.size(); ++i) {
            s << i << ") exec";
            for (const std::string& a : jobs[i].argv)
                s << ' ' << ShellQuote(a);
            if (!jobs[i].log.empty())
                s << " >>" << ShellQuote(jobs[i].log) << " 2>&1";
            s << " ;;\n";
        }
        s << "esac\necho \"screenlit: no job for array task $SLURM_ARRAY_TASK_ID\" >&2\nexit 2\n";
        if (!s)
            throw Error(script.string() + ": cannot write");
    }
    std::string array = "--array=0-" + std::to_string(jobs.size() - 1);
    if (r.max_running > 0)
        array += "%" + std::to_string(r.max_running);
    std::vector<std::string> argv = {"sbatch", "--parsable", array, "--job-name=screenlit-" + name,
                                     "--output=" + (fs::path(work_dir) / "logs" / "slurm-%A_%a.out").string(),
                                     "--chdir=" + fs::current_path().string(),
                                     "--cpus-per-task=" + std::to_string(std::max(1, r.job_cpus)),
                                     "--mem=" + std::to_string(mem_mib) + "M"};
    if (!r.partition.empty())
        argv.push_back("--partition=" + r.partition);
    if (!after.empty())
        argv.push_back("--dependency=afterok:" + after);
    for (const std::string& a : r.sbatch_args)
        argv.push_back(a);
    argv.push_back(script.string());
    std::string out;
    const int rc = RunCommand(argv, &out, false, true);
    const std::vector<std::string> lines = Lines(out);
    if (rc != 0 || lines.empty())
        throw Error("--slurm: sbatch could not submit " + script.string() + ": " + ErrorLine(out));
    std::string id = lines.back();
    id = id.substr(0, id.find(';'));  // "jobid;cluster"
    if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos)
        throw Error("sbatch: unexpected answer '" + lines.back() + "'");
    return id;
}

std::vector<SchedulerState> SlurmStates(const std::vector<std::string>& ids) {
    std::vector<SchedulerState> v;
    if (ids.empty() || !HaveCommand("squeue"))
        return v;
    std::string list;
    for (const std::string& id : ids)
        list += (list.empty() ? "" : ",") + id;
    std::string out;
    // One id at a time: squeue fails for a list that holds a job the controller has forgotten.
    // -r lists every array task on its own line ("7_3").
    for (const std::string& id : ids)
        RunCommand({"squeue", "-h", "-r", "-o", "%i|%T|%r", "-j", id}, &out, true);
    {
        for (const std::string& line : Lines(out)) {
            SchedulerState s;
            std::istringstream in(line);
            std::getline(in, s.id, '|');
            std::getline(in, s.state, '|');
            std::getline(in, s.reason, '|');
            v.push_back(s);
        }
    }
    std::set<std::string> known;
    for (const SchedulerState& s : v)
        known.insert(s.id);
    // Ended jobs: scontrol keeps them for MinJobAge (300 s by default); sacct where accounting is on.
    for (const std::string& id : ids) {
        out.clear();
        if (RunCommand({"scontrol", "-o", "show", "job", id}, &out, true) != 0)
            continue;
        for (const std::string& line : Lines(out)) {
            auto field = [&](const std::string& key) {
                const size_t at = line.find(key + "=");
                if (at == std::string::npos)
                    return std::string();
                const size_t b = at + key.size() + 1;
                return line.substr(b, line.find(' ', b) - b);
            };
            SchedulerState s;
            const std::string task = field("ArrayTaskId");
            s.id = field("ArrayJobId").empty() ? field("JobId") : field("ArrayJobId") + "_" + task;
            s.state = field("JobState");
            s.reason = field("Reason");
            if (!s.id.empty() && !known.count(s.id) && task.find('[') == std::string::npos &&
                task.find('-') == std::string::npos) {
                known.insert(s.id);
                v.push_back(s);
            }
        }
    }
    if (HaveCommand("sacct")) {
        out.clear();
        if (RunCommand({"sacct", "-n", "-P", "-X", "-o", "JobID,State", "-j", list}, &out, true) == 0)
            for (const std::string& line : Lines(out)) {
                SchedulerState s;
                std::istringstream in(line);
                std::getline(in, s.id, '|');
                std::getline(in, s.state, '|');
                s.state = s.state.substr(0, s.state.find(' '));  // "CANCELLED by 0"
                if (!s.id.empty() && !known.count(s.id) && s.id.find('[') == std::string::npos) {
                    known.insert(s.id);
                    v.push_back(s);
                }
            }
    }
    return v;
}

void SlurmWait(const std::vector<std::string>& ids, const std::string& label, size_t total,
               const std::function<size_t()>& done) {
    ProgressBar bar(label);
    for (;;) {
        // One id at a time: squeue fails (and prints nothing) for a job the controller forgot.
        std::string out;
        for (const std::string& id : ids)
            RunCommand({"squeue", "-h", "-o", "%i|%T|%r", "-j", id}, &out, true);
        const std::vector<std::string> lines = Lines(out);
        if (done)
            bar.Update(std::min(total, done()), total);
        if (lines.empty())
            return;
        std::vector<std::string> stuck;
        for (const std::string& l : lines)
            if (l.find("DependencyNeverSatisfied") != std::string::npos)
                stuck.push_back(l.substr(0, l.find('|')));
        if (stuck.size() == lines.size()) {
            for (const std::string& id : stuck)
                RunCommand({"scancel", id}, nullptr, true);
            return;
        }
        std::this_thread::sleep_for(std::chrono::seconds(1));
    }
}

}  // namespace screenlit::cli
