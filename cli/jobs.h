// SPDX-License-Identifier: MIT
// screenlit CLI — running `screenlit` jobs: as child processes here (N at a time), or as a
// Slurm job array through sbatch, with squeue/scontrol/sacct for what the scheduler knows.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "fit_args.h"

namespace screenlit::cli {

struct Job {
    std::string name;               ///< for messages
    std::vector<std::string> argv;  ///< argv[0]: the program
    std::string log;                ///< stdout and stderr, appended
};

/// This executable's absolute path (what jobs run).
std::string SelfExe();

/// Runs `argv`, its standard output into `out` (stderr passes through); returns its exit status
/// (128 + signal when killed, 127 when it could not start). `quiet`: its stderr to /dev/null;
/// `merge`: its stderr into `out` too.
int RunCommand(const std::vector<std::string>& argv, std::string* out = nullptr, bool quiet = false,
               bool merge = false);

/// Throws an Error (one line, naming --local as the alternative) when Slurm's commands are
/// missing or its controller does not answer.
void CheckSlurmReachable();

/// Runs the jobs here, `workers` at a time (that many worker processes, each running `screenlit`
/// command lines one after another), with a progress bar titled `label`; returns each job's exit
/// status (128 + signal for a job that crashed its worker). SIGINT/SIGTERM stops the workers
/// (their outputs are staged: nothing half-written). Every job's argv[0] is this executable.
std::vector<int> RunLocal(const std::vector<Job>& jobs, int workers, const std::string& label);
/// The worker's side (`screenlit batch --worker`): jobs from stdin, statuses to stdout.
int RunJobWorker();

/// Submits the jobs as one Slurm job array (task i runs jobs[i]) with `mem_mib` per task,
/// after `after` (a job id whose success it waits for: "afterok"), the script and the
/// scheduler's own output in `work_dir`. Returns the array's job id. Throws Error (sbatch's message).
std::string SubmitSlurm(const std::vector<Job>& jobs, const RunnerArgs& r, const std::string& work_dir,
                        const std::string& name, size_t mem_mib, const std::string& after = "");

/// Jobs as the scheduler sees them: squeue for those queued or running, then scontrol (jobs
/// ended within MinJobAge) and sacct (where accounting is configured) for the others.
struct SchedulerState {
    std::string id;      ///< "A_T" for array tasks
    std::string state;   ///< PENDING, RUNNING, COMPLETED, FAILED, CANCELLED, TIMEOUT, OUT_OF_MEMORY, …
    std::string reason;  ///< squeue's reason for a pending job
};
/// The state of each job or array task in `ids` (array ids expand to their tasks) that the
/// scheduler still knows; empty when Slurm's commands are missing.
std::vector<SchedulerState> SlurmStates(const std::vector<std::string>& ids);

/// Waits while any of `ids` is pending or running; a job whose dependency can never be met
/// (one it waited for failed) is cancelled. `done()` (optional) gives a count for the bar.
void SlurmWait(const std::vector<std::string>& ids, const std::string& label, size_t total,
               const std::function<size_t()>& done);

}  // namespace screenlit::cli
