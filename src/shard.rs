//! Which shard of a dataset this process makes: `--shard I/N` on the command line, or the
//! array index and size of the engine that started it (Slurm job arrays, Kubernetes Indexed
//! Jobs, AWS Batch and Google Cloud Batch array jobs). Unit `u` of a dataset belongs to shard
//! `u mod N`, so each shard's files depend only on the config, the seed and its units.

use anyhow::{bail, Context, Result};
use std::fmt;

/// Shard `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// The whole dataset in one process.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 {
            bail!("a dataset has at least one shard (got {index}/{count})");
        }
        if index >= count {
            bail!("shard index {index} is out of range for {count} shards: indices run from 0 to {}", count - 1);
        }
        Ok(Shard { index, count })
    }

    /// Whether unit `unit` is this shard's.
    pub fn owns(&self, unit: usize) -> bool {
        unit % self.count == self.index
    }

    /// The shard that owns unit `unit`.
    pub fn owner(unit: usize, count: usize) -> usize {
        unit % count
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = anyhow::Error;

    /// `I/N`, e.g. `3/8`. The error is one message (command-line parsers show only that).
    fn from_str(s: &str) -> Result<Shard> {
        let (i, n) = s.split_once('/').with_context(|| format!("expected INDEX/COUNT, e.g. 0/4, not {s:?}"))?;
        let number = |what: &str, v: &str| v.trim().parse::<usize>().map_err(|_| anyhow::anyhow!("{what} {v:?} is not a number"));
        let (index, count) = (number("index", i)?, number("count", n)?);
        Shard::new(index, count).map_err(|e| anyhow::anyhow!("{e:#}"))
    }
}

/// This process's shard and where it came from, for the run to print.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Resolved {
    pub shard: Shard,
    pub source: String,
}

/// The environment variable that gives the shard count where the engine does not (a Kubernetes
/// Indexed Job sets only `JOB_COMPLETION_INDEX`; a resubmitted Slurm task is an array of one);
/// `--shards N` wins over it.
pub(crate) const SHARDS_VARIABLE: &str = "ARSYNTH_SHARDS";

/// The shard from `--shard` (`flag`), else from the environment (`env` looks a variable up),
/// else the whole dataset. The count given by `--shards` (`shards`), else by `ARSYNTH_SHARDS`,
/// wins over the engine's own: Kubernetes gives none, and a resubmitted Slurm task is an
/// array of one.
pub(crate) fn resolve(flag: Option<Shard>, shards: Option<usize>, env: impl Fn(&str) -> Option<String>) -> Result<Resolved> {
    if let Some(shard) = flag {
        return Ok(Resolved { shard, source: "--shard".into() });
    }
    let number = |name: &str| -> Result<Option<usize>> {
        match env(name) {
            None => Ok(None),
            Some(v) => v.trim().parse().map(Some).with_context(|| format!("environment variable {name}={v:?} is not a number")),
        }
    };
    let explicit = match shards {
        Some(n) => Some((n, "--shards".to_string())),
        None => number(SHARDS_VARIABLE)?.map(|n| (n, format!("{SHARDS_VARIABLE}={n}"))),
    };
    if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
        return from_slurm(id, explicit, &number);
    }
    if let Some(index) = number("JOB_COMPLETION_INDEX")? {
        let Some((count, how)) = explicit else {
            bail!("JOB_COMPLETION_INDEX={index} (a Kubernetes Indexed Job) gives no shard count: pass --shards N or set {SHARDS_VARIABLE}");
        };
        return found(index, count, &format!("JOB_COMPLETION_INDEX (Kubernetes Indexed Job), the count from {how}"));
    }
    if let Some(index) = number("AWS_BATCH_JOB_ARRAY_INDEX")? {
        let count = match explicit {
            Some((n, _)) => n,
            None => number("AWS_BATCH_JOB_ARRAY_SIZE")?.context("AWS_BATCH_JOB_ARRAY_INDEX is set but AWS_BATCH_JOB_ARRAY_SIZE is not")?,
        };
        return found(index, count, "AWS_BATCH_JOB_ARRAY_INDEX of AWS_BATCH_JOB_ARRAY_SIZE");
    }
    if let Some(index) = number("BATCH_TASK_INDEX")? {
        let count = match explicit {
            Some((n, _)) => n,
            None => number("BATCH_TASK_COUNT")?.context("BATCH_TASK_INDEX is set but BATCH_TASK_COUNT is not")?,
        };
        return found(index, count, "BATCH_TASK_INDEX of BATCH_TASK_COUNT (Google Cloud Batch)");
    }
    match shards {
        Some(n) if n != 1 => bail!("--shards {n} without a shard index: pass --shard I/{n}, or run under an array job"),
        _ => Ok(Resolved { shard: Shard::WHOLE, source: "one process (no --shard, no array job in the environment)".into() }),
    }
}

/// A Slurm array task. With an explicit count the task ID is the shard index itself, so a
/// task resubmitted alone (`sbatch --array=5`) stays shard 5; without one, the index is the
/// task's place in its array (`--array=10-13`, `--array=0-15:4`) and the count the array's.
fn from_slurm(id: usize, explicit: Option<(usize, String)>, number: &dyn Fn(&str) -> Result<Option<usize>>) -> Result<Resolved> {
    if let Some((count, how)) = explicit {
        return found(id, count, &format!("Slurm array task {id}, the count from {how}"));
    }
    let (min, max, count) = (number("SLURM_ARRAY_TASK_MIN")?, number("SLURM_ARRAY_TASK_MAX")?, number("SLURM_ARRAY_TASK_COUNT")?);
    let (first, step) = (min.unwrap_or(0), number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1));
    let Some(offset) = id.checked_sub(first) else {
        bail!("SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={first}");
    };
    if offset % step != 0 {
        bail!(
            "SLURM_ARRAY_TASK_ID={id} is not on its array's steps ({first}, {}, …): set {SHARDS_VARIABLE} to the shard count",
            first + step
        );
    }
    let count = match (count, max) {
        (Some(c), _) => c,
        (None, Some(max)) if max >= first => (max - first) / step + 1,
        _ => bail!(
            "SLURM_ARRAY_TASK_ID={id} is set but neither SLURM_ARRAY_TASK_COUNT nor SLURM_ARRAY_TASK_MIN/MAX: cannot tell the shard count"
        ),
    };
    if count == 1 {
        bail!(
            "Slurm array task {id} is an array of one task (a task resubmitted alone?), which gives no shard count: set {SHARDS_VARIABLE} (or --shards) to the dataset's shard count, so that it runs shard {id} and not the whole dataset (deploy/slurm/submit.sh sets it; {SHARDS_VARIABLE}=1 runs the whole dataset)"
        );
    }
    found(offset / step, count, &format!("Slurm array task {id} of {first}–{}", first + (count - 1) * step))
}

fn found(index: usize, count: usize, how: &str) -> Result<Resolved> {
    let shard = Shard::new(index, count).with_context(|| format!("shard from {how}"))?;
    Ok(Resolved { shard, source: how.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| map.get(k).cloned()
    }

    #[test]
    fn flags_parse_and_bad_ones_say_why() {
        assert_eq!("3/8".parse::<Shard>().unwrap(), Shard { index: 3, count: 8 });
        for (bad, why) in [
            ("4/4", "out of range"),
            ("0/0", "at least one shard"),
            ("x", "INDEX/COUNT"),
            ("a/3", "not a number"),
            ("1/-2", "not a number"),
        ] {
            let e = format!("{:#}", bad.parse::<Shard>().unwrap_err());
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn every_engine_gives_its_index_and_count() {
        let r = resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap();
        assert_eq!(r.shard, Shard { index: 2, count: 4 });
        assert!(r.source.contains("Slurm array task 2 of 0–3"), "{}", r.source);
        // An array 10-13: index relative to the minimum.
        let r = resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "12"), ("SLURM_ARRAY_TASK_MIN", "10"), ("SLURM_ARRAY_TASK_MAX", "13")]))
            .unwrap();
        assert_eq!(r.shard, Shard { index: 2, count: 4 });
        let r = resolve(None, Some(5), env(&[("JOB_COMPLETION_INDEX", "4")])).unwrap();
        assert_eq!(r.shard, Shard { index: 4, count: 5 });
        let r = resolve(None, None, env(&[("JOB_COMPLETION_INDEX", "1"), (SHARDS_VARIABLE, "3")])).unwrap();
        assert_eq!(r.shard, Shard { index: 1, count: 3 });
        let r = resolve(None, None, env(&[("AWS_BATCH_JOB_ARRAY_INDEX", "0"), ("AWS_BATCH_JOB_ARRAY_SIZE", "2")])).unwrap();
        assert_eq!(r.shard, Shard { index: 0, count: 2 });
        let r = resolve(None, None, env(&[("BATCH_TASK_INDEX", "6"), ("BATCH_TASK_COUNT", "7")])).unwrap();
        assert_eq!(r.shard, Shard { index: 6, count: 7 });
        // A stepped array: the task's place in it.
        let r = resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "8"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_STEP", "4")]))
            .unwrap();
        assert_eq!(r.shard, Shard { index: 2, count: 4 });
        // A task resubmitted alone (sbatch --array=1) with the count set stays shard 1 of 4;
        // without it, it is refused rather than run as the whole dataset.
        let alone =
            [("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MIN", "1"), ("SLURM_ARRAY_TASK_MAX", "1"), ("SLURM_ARRAY_TASK_COUNT", "1")];
        let with_count: Vec<(&str, &str)> = alone.iter().copied().chain([(SHARDS_VARIABLE, "4")]).collect();
        let r = resolve(None, None, env(&with_count)).unwrap();
        assert_eq!(r.shard, Shard { index: 1, count: 4 });
        assert!(r.source.contains("ARSYNTH_SHARDS=4"), "{}", r.source);
        assert_eq!(resolve(None, Some(4), env(&alone)).unwrap().shard, Shard { index: 1, count: 4 });
        let e = format!("{:#}", resolve(None, None, env(&alone)).unwrap_err());
        assert!(e.contains("array of one task") && e.contains(SHARDS_VARIABLE), "{e}");
        // The flag wins; nothing set is one process.
        let r = resolve(Some(Shard { index: 1, count: 2 }), None, env(&[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_COUNT", "4")]))
            .unwrap();
        assert_eq!(r.shard, Shard { index: 1, count: 2 });
        assert_eq!(resolve(None, None, env(&[])).unwrap().shard, Shard::WHOLE);
    }

    #[test]
    fn missing_counts_and_bad_values_are_errors() {
        let e = format!("{:#}", resolve(None, None, env(&[("JOB_COMPLETION_INDEX", "1")])).unwrap_err());
        assert!(e.contains("--shards") && e.contains(SHARDS_VARIABLE), "{e}");
        let e = format!("{:#}", resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap_err());
        assert!(e.contains("out of range"), "{e}");
        let e = format!("{:#}", resolve(None, None, env(&[("SLURM_ARRAY_TASK_ID", "one")])).unwrap_err());
        assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
        assert!(resolve(None, Some(3), env(&[])).is_err());
        assert!(Shard { index: 1, count: 3 }.owns(4) && !Shard { index: 1, count: 3 }.owns(5));
    }
}
