//! Independent runs spread over cores and machines: a campaign's cases, an
//! envelope's points.
//!
//! On one machine, [`par_map`] runs the items on every core (rayon's pool:
//! `--jobs N`, or `RAYON_NUM_THREADS`), in any order, with a progress bar
//! on a terminal, and returns the results in item order. Across machines,
//! `--shard I/N` runs every N-th item from the I-th ([`Shard::picks`]) and
//! writes a [`Partial`]; [`merge`] checks a set of partials for one job and
//! config, all shards there and no item twice, and gives the results in
//! item order, which the job's own report function turns into exactly the
//! report of one unsharded run.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One slice of N: items `I-1`, `I-1+N`, `I-1+2N`, ... (1 ≤ I ≤ N).
/// Interleaved, so that every slice has its share of each kind of item.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which slice, from 1.
    pub index: usize,
    /// How many slices.
    pub count: usize,
}

impl Shard {
    /// Whether item `k` (from 0) belongs to this slice.
    pub fn picks(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected I/N with 1 <= I <= N, e.g. 2/8");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// The format tag of a partial result.
pub const PARTIAL_FORMAT: &str = "railsteer-partial/1";

/// What one slice of a job produced: enough to check that the slices
/// belong together, and each result with its place in the whole job.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Partial<T> {
    /// [`PARTIAL_FORMAT`].
    pub format: String,
    /// The job: `campaign-sim`, `campaign-launch`, `envelope`.
    pub job: String,
    /// The railsteer version that ran it.
    pub version: String,
    /// This slice.
    pub shard: Shard,
    /// Items in the whole job.
    pub total: usize,
    /// The config the job ran on, as `config.toml` has it: every slice must
    /// have run the same.
    pub config_toml: String,
    /// Each result of this slice with its item's index in the whole job.
    pub items: Vec<(usize, T)>,
}

impl<T> Partial<T> {
    /// A slice's results: `results[j]` is the `j`-th item `shard` picks.
    pub fn new(
        job: &str,
        shard: Shard,
        total: usize,
        config_toml: String,
        results: Vec<T>,
    ) -> Self {
        let picked = (0..total).filter(|&k| shard.picks(k));
        Self {
            format: PARTIAL_FORMAT.into(),
            job: job.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            shard,
            total,
            config_toml,
            items: picked.zip(results).collect(),
        }
    }
}

/// The file a sharded run writes into its run folder.
pub const PARTIAL_FILE: &str = "partial.json";

impl Shard {
    /// The run folder's stem of this slice of job `stem`
    /// (`campaign-sim-shard-2of8`).
    pub fn run_stem(&self, stem: &str) -> String {
        format!("{stem}-shard-{}of{}", self.index, self.count)
    }
}

/// Writes a slice's `partial` into its run folder `dir` and says so: the
/// JSON itself with `json`, otherwise how many of the job's `what` (cases,
/// points) it ran, of which `failed` failed, and where the file is.
pub fn write_partial<T: Serialize>(
    dir: &Path,
    partial: &Partial<T>,
    (what, failed): (&str, usize),
    json: bool,
) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(partial)?;
    let file = dir.join(PARTIAL_FILE);
    std::fs::write(&file, format!("{text}\n"))
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", file.display()))?;
    if json {
        crate::outln!("{text}");
    } else {
        crate::outln!(
            "slice {}: {} of the {} {what}, {failed} failed; the report and its verdict come \
             from `railsteer merge` with every slice",
            partial.shard,
            partial.items.len(),
            partial.total
        );
        crate::outln!("partial result: {}", file.display());
    }
    Ok(())
}

/// Why a set of partials does not make a whole job.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A partial could not be read or parsed.
    #[error("{path}: {why}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        why: String,
    },
    /// The partials do not belong together, or some are missing.
    #[error("{0}")]
    Mismatch(String),
}

/// Reads the job tag of a partial (a `partial.json`, or a run folder
/// holding one), to tell which job's merge it needs.
pub fn job_of(path: &Path) -> Result<String, MergeError> {
    #[derive(Deserialize)]
    struct Head {
        format: String,
        job: String,
    }
    let (file, text) = read(path)?;
    let head: Head = serde_json::from_str(&text).map_err(|e| MergeError::Read {
        path: file.clone(),
        why: format!("not a railsteer partial result: {e}"),
    })?;
    if head.format != PARTIAL_FORMAT {
        return Err(MergeError::Read {
            path: file,
            why: format!(
                "format `{}`, this railsteer reads `{PARTIAL_FORMAT}`",
                head.format
            ),
        });
    }
    Ok(head.job)
}

fn read(path: &Path) -> Result<(PathBuf, String), MergeError> {
    let file = if path.is_dir() {
        path.join(PARTIAL_FILE)
    } else {
        path.to_path_buf()
    };
    let text = std::fs::read_to_string(&file).map_err(|e| MergeError::Read {
        path: file.clone(),
        why: e.to_string(),
    })?;
    Ok((file, text))
}

/// Reads the partials at `paths` (files, or run folders holding one) of
/// job `job` and returns the config they ran on and every result in item
/// order. Every slice of one job, config and version must be there once.
pub fn merge<T: DeserializeOwned>(
    job: &str,
    paths: &[PathBuf],
) -> Result<(String, Vec<T>), MergeError> {
    let mismatch = |s: String| Err(MergeError::Mismatch(s));
    let mut parts: Vec<(PathBuf, Partial<T>)> = Vec::new();
    for p in paths {
        let (file, text) = read(p)?;
        let part: Partial<T> = serde_json::from_str(&text).map_err(|e| MergeError::Read {
            path: file.clone(),
            why: format!("not a `{job}` partial result of this railsteer: {e}"),
        })?;
        parts.push((file, part));
    }
    let Some((first_file, first)) = parts.first() else {
        return mismatch("no partial results given".into());
    };
    let count = first.shard.count;
    let mut seen: Vec<Option<&Path>> = vec![None; count];
    for (file, p) in &parts {
        let f = file.display();
        let ff = first_file.display();
        if p.format != PARTIAL_FORMAT {
            return mismatch(format!(
                "{f}: format `{}`, expected `{PARTIAL_FORMAT}`",
                p.format
            ));
        }
        if p.job != job {
            return mismatch(format!("{f}: a `{}` result, not `{job}`", p.job));
        }
        if p.version != first.version {
            return mismatch(format!(
                "{f} was run by railsteer {}, {ff} by {}",
                p.version, first.version
            ));
        }
        if p.shard.count != count || p.total != first.total {
            return mismatch(format!(
                "{f} is slice {} of {} items, {ff} slice {} of {}: not one job",
                p.shard, p.total, first.shard, first.total
            ));
        }
        if p.config_toml != first.config_toml {
            return mismatch(format!("{f} ran on another config than {ff}"));
        }
        match seen[p.shard.index - 1].replace(file) {
            Some(other) => {
                return mismatch(format!(
                    "slice {} given twice: {} and {f}",
                    p.shard,
                    other.display()
                ))
            }
            None => {
                let expected = (0..p.total).filter(|&k| p.shard.picks(k)).count();
                let right = p.items.len() == expected
                    && p.items
                        .iter()
                        .all(|(k, _)| *k < p.total && p.shard.picks(*k));
                if !right {
                    return mismatch(format!(
                        "{f}: slice {} should hold {expected} of the {} items, it holds {} \
                         (a file cut short or edited?)",
                        p.shard,
                        p.total,
                        p.items.len()
                    ));
                }
            }
        }
    }
    let missing: Vec<String> = (1..=count)
        .filter(|i| seen[i - 1].is_none())
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return mismatch(format!("slices missing: {}", missing.join(", ")));
    }
    let (total, config_toml) = (first.total, first.config_toml.clone());
    let mut slots: Vec<Option<T>> = (0..total).map(|_| None).collect();
    for (_, p) in parts {
        for (k, r) in p.items {
            slots[k] = Some(r);
        }
    }
    let results = slots
        .into_iter()
        .enumerate()
        .map(|(k, r)| r.ok_or_else(|| MergeError::Mismatch(format!("item {k} missing"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((config_toml, results))
}

/// Runs `f` on every item on every core of the current rayon pool, with a
/// progress bar titled `what` on a terminal (none otherwise), and returns
/// the results in item order.
pub fn par_map<T: Sync, R: Send>(what: &str, items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    use rayon::prelude::*;
    let bar = progress(what, items.len());
    let out = items
        .par_iter()
        .map(|x| {
            let r = f(x);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

/// A progress bar on stderr for `n` steps (hidden when stderr is not a
/// terminal).
pub fn progress(what: &str, n: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(n as u64);
    let style = indicatif::ProgressStyle::with_template(
        "{prefix} [{bar:40}] {pos}/{len} {elapsed_precise} (about {eta} left)",
    )
    .map(|s| s.progress_chars("=> "));
    if let Ok(style) = style {
        bar.set_style(style);
    }
    bar.set_prefix(what.to_string());
    bar
}

/// Runs `f` in a rayon pool of `jobs` threads (`None`: the global pool,
/// one thread per core or `RAYON_NUM_THREADS`).
pub fn with_jobs<R: Send>(jobs: Option<usize>, f: impl FnOnce() -> R + Send) -> anyhow::Result<R> {
    match jobs {
        None => Ok(f()),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()?
            .install(f)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_reads_as_i_of_n_and_refuses_anything_else() {
        let s: Shard = "2/5".parse().unwrap();
        assert_eq!(s, Shard { index: 2, count: 5 });
        assert_eq!(s.to_string(), "2/5");
        for bad in ["0/3", "4/3", "3", "a/3", "1/0", "-1/3", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("I/N"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_slices_cover_every_item_once() {
        for count in 1..6 {
            for k in 0..40 {
                let owners = (1..=count)
                    .filter(|&index| Shard { index, count }.picks(k))
                    .count();
                assert_eq!(owners, 1);
            }
        }
    }

    fn write_parts(dir: &Path, count: usize, total: usize, cfg: &str) -> Vec<PathBuf> {
        (1..=count)
            .map(|index| {
                let shard = Shard { index, count };
                let results: Vec<u64> = (0..total)
                    .filter(|&k| shard.picks(k))
                    .map(|k| 10 * k as u64)
                    .collect();
                let p = Partial::new("test-job", shard, total, cfg.into(), results);
                let path = dir.join(format!("p{index}.json"));
                std::fs::write(&path, serde_json::to_string(&p).unwrap()).unwrap();
                path
            })
            .collect()
    }

    #[test]
    fn slices_merge_in_item_order_whatever_order_they_come_in() {
        let dir = tempfile::tempdir().unwrap();
        let mut paths = write_parts(dir.path(), 3, 10, "cfg");
        paths.reverse();
        assert_eq!(job_of(&paths[0]).unwrap(), "test-job");
        let (cfg, r) = merge::<u64>("test-job", &paths).unwrap();
        assert_eq!(cfg, "cfg");
        assert_eq!(r, (0..10).map(|k| 10 * k).collect::<Vec<u64>>());
    }

    #[test]
    fn a_missing_a_doubled_or_a_foreign_slice_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let paths = write_parts(dir.path(), 3, 10, "cfg");
        let e = merge::<u64>("test-job", &paths[..2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("slices missing: 3/3"), "{e}");
        let twice = [paths[0].clone(), paths[0].clone(), paths[1].clone()];
        let e = merge::<u64>("test-job", &twice).unwrap_err().to_string();
        assert!(e.contains("slice 1/3 given twice"), "{e}");
        let e = merge::<u64>("other-job", &paths).unwrap_err().to_string();
        assert!(e.contains("not `other-job`"), "{e}");
        let other = tempfile::tempdir().unwrap();
        let mut mixed = write_parts(other.path(), 3, 10, "another cfg");
        mixed[0] = paths[0].clone();
        let e = merge::<u64>("test-job", &mixed).unwrap_err().to_string();
        assert!(e.contains("ran on another config"), "{e}");
        // Cut short: a slice with an item less.
        let text = std::fs::read_to_string(&paths[2]).unwrap();
        let mut p: Partial<u64> = serde_json::from_str(&text).unwrap();
        p.items.pop();
        std::fs::write(&paths[2], serde_json::to_string(&p).unwrap()).unwrap();
        let e = merge::<u64>("test-job", &paths).unwrap_err().to_string();
        assert!(
            e.contains("should hold 3 of the 10 items, it holds 2"),
            "{e}"
        );
        // Not JSON at all, or no file.
        std::fs::write(&paths[2], "{ half").unwrap();
        let e = merge::<u64>("test-job", &paths).unwrap_err().to_string();
        assert!(
            e.contains("p3.json") && e.contains("not a `test-job` partial"),
            "{e}"
        );
        let e = job_of(&dir.path().join("nothing.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nothing.json"), "{e}");
    }
}
