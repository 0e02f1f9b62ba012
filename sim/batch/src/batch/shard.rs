//! Which shard a task runs: from the options, a Slurm array or a Kubernetes Indexed Job.

use super::BatchError;

/// The shard from the options or the environment; [`shard_from_env`] with the process's
/// environment.
pub fn shard_from(index: Option<u64>, count: Option<u64>) -> Result<(u64, u64), BatchError> {
    shard_from_env(index, count, &|k| {
        std::env::var_os(k).map(|v| v.to_string_lossy().into_owned())
    })
}

/// The shard (index, count) of this task, from the options or the environment `env`:
///
/// 1. `--shard-index i --shard-count n`: shard i of n; the environment is not read.
/// 2. `SLURM_ARRAY_TASK_ID` set, with `--shard-count n`: the array task id is the shard
///    index (it must be below n). A resubmitted task (`sbatch --array=7 ... --shard-count
///    50`) runs its own shard.
/// 3. `SLURM_ARRAY_TASK_ID` set, no `--shard-count`: the task's place in the array,
///    (ID − `SLURM_ARRAY_TASK_MIN`) / `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT`
///    shards: `--array=0-3`, `--array=1-4` and `--array=0-6:2` each run shards 0-3 of 4.
///    Refused when a variable is missing or not an integer, the id is not on the grid
///    MIN + k·STEP, the array is not a regular range (MIN + (COUNT − 1)·STEP ≠ MAX, or k
///    ≥ COUNT), or COUNT is 1 (most likely one task of a larger array resubmitted, which
///    would otherwise run the whole batch): each message names the variables and the fix.
/// 4. `JOB_COMPLETION_INDEX` (Kubernetes Indexed Jobs) with `--shard-count n`.
/// 5. Otherwise shard 0 of `--shard-count` (default 1: the whole batch).
pub fn shard_from_env(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<(u64, u64), BatchError> {
    let bad = |m: String| BatchError::Option(m);
    // The variable `k` as an integer; `None` when unset.
    let int = |k: &str| -> Result<Option<u64>, BatchError> {
        match env(k) {
            None => Ok(None),
            Some(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
                bad(format!(
                    "{k}={v:?} is not a non-negative integer: cannot tell this task's shard; give --shard-count N (with SLURM_ARRAY_TASK_ID the array task id is then the shard index), or --shard-index i --shard-count N"
                ))
            }),
        }
    };
    let (i, n) = match (index, count) {
        (Some(i), Some(n)) => (i, n),
        (Some(_), None) => return Err(bad("--shard-index needs --shard-count".into())),
        (None, count) => {
            if let Some(id) = int("SLURM_ARRAY_TASK_ID")? {
                match count {
                    Some(n) => {
                        if id >= n {
                            return Err(bad(format!(
                                "SLURM_ARRAY_TASK_ID={id} with --shard-count {n}: with --shard-count the array task id is the shard index, which must be below {n}; submit --array=0-{} (resubmit a failed task by its own id, e.g. --array=3), give --shard-index i for another numbering, or drop --shard-count to number the tasks from SLURM_ARRAY_TASK_MIN/_STEP/_COUNT",
                                n.saturating_sub(1),
                            )));
                        }
                        (id, n)
                    }
                    None => slurm_array_shard(id, &int)?,
                }
            } else if let Some(i) = int("JOB_COMPLETION_INDEX")? {
                let n = count.ok_or_else(|| {
                    bad(format!(
                        "JOB_COMPLETION_INDEX={i} is set: give --shard-count (the Job's completions)"
                    ))
                })?;
                (i, n)
            } else {
                (0, count.unwrap_or(1))
            }
        }
    };
    if n == 0 || i >= n {
        return Err(bad(format!(
            "shard index {i} must be below the shard count {n} (> 0)"
        )));
    }
    Ok((i, n))
}

/// Rule 3 of [`shard_from_env`]: the shard of array task `id` from the array's
/// `SLURM_ARRAY_TASK_MIN`/`_STEP`/`_COUNT`/`_MAX`.
fn slurm_array_shard(
    id: u64,
    int: &dyn Fn(&str) -> Result<Option<u64>, BatchError>,
) -> Result<(u64, u64), BatchError> {
    let fix = "give --shard-count N (N: the array's task count; the array task id is then the shard index, so submit --array=0-(N-1))";
    let need = |k: &str| -> Result<u64, BatchError> {
        int(k)?.ok_or_else(|| {
            BatchError::Option(format!(
                "SLURM_ARRAY_TASK_ID={id} is set but {k} is not: the shard count is unknown (running the whole batch in every task would repeat it); {fix}"
            ))
        })
    };
    let count = need("SLURM_ARRAY_TASK_COUNT")?;
    let min = need("SLURM_ARRAY_TASK_MIN")?;
    let step = need("SLURM_ARRAY_TASK_STEP")?;
    let array = format!(
        "SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_STEP={step}, SLURM_ARRAY_TASK_COUNT={count}"
    );
    if count == 0 || step == 0 {
        return Err(BatchError::Option(format!(
            "{array}: a count or step of 0 is not an array; {fix}"
        )));
    }
    if count == 1 {
        return Err(BatchError::Option(format!(
            "{array}: a one-task array is most likely one task of a larger array resubmitted (sbatch --array={id}), and would run the whole batch; give --shard-count N (the original array's task count) to run shard {id} of N, or --shard-index 0 --shard-count 1 to run the whole batch in this task"
        )));
    }
    if id < min || !(id - min).is_multiple_of(step) {
        return Err(BatchError::Option(format!(
            "{array}: the id is not on the array's grid MIN + k·STEP; submit a range (--array=0-(N-1), or with a :step) or {fix}"
        )));
    }
    let k = (id - min) / step;
    let max = int("SLURM_ARRAY_TASK_MAX")?;
    let regular = max.is_none_or(|max| {
        Some(max)
            == (count - 1)
                .checked_mul(step)
                .and_then(|d| d.checked_add(min))
    });
    if k >= count || !regular {
        return Err(BatchError::Option(format!(
            "{array}, SLURM_ARRAY_TASK_MAX={}: the array is not a regular range MIN, MIN+STEP, ..., MIN+(COUNT-1)·STEP (a list such as --array=0,3,7, for which Slurm 22.05 sets STEP=1, or a part of an array resubmitted?); submit a range or {fix}",
            max.map_or_else(|| "unset".to_owned(), |m| m.to_string())
        )));
    }
    Ok((k, count))
}
