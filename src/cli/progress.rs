//! Progress of long jobs (`eval`, `dataset`): a bar with an ETA on a
//! terminal; off a terminal (CI, ssh, systemd), where a bar would print
//! nothing until the end, a plain line on stderr every few seconds
//! (`RISKPLAN_PROGRESS_MS`, default 5000).

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One job's progress; `inc` may be called from several threads.
pub(crate) struct Progress {
    bar: Option<ProgressBar>,
    what: String,
    unit: &'static str,
    len: u64,
    done: AtomicU64,
    started: Instant,
    every: Duration,
    last: Mutex<Instant>,
}

impl Progress {
    /// `len` steps of `unit` (tasks, maps) of the job `what`.
    pub(crate) fn new(len: u64, what: &str, unit: &'static str) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(len);
            let template = format!("{{prefix}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, eta {{eta}}");
            b.set_style(ProgressStyle::with_template(&template).expect("valid template").progress_chars("=> "));
            b.set_prefix(what.to_string());
            b
        });
        let every = std::env::var("RISKPLAN_PROGRESS_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(5000);
        let now = Instant::now();
        Progress {
            bar,
            what: what.into(),
            unit,
            len,
            done: AtomicU64::new(0),
            started: now,
            every: Duration::from_millis(every),
            last: Mutex::new(now),
        }
    }

    /// One more step done.
    pub(crate) fn inc(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
            return;
        }
        let now = Instant::now();
        let Ok(mut last) = self.last.lock() else { return };
        if now.duration_since(*last) < self.every && done < self.len {
            return;
        }
        *last = now;
        let elapsed = now.duration_since(self.started).as_secs_f64();
        let left = if done > 0 { elapsed / done as f64 * (self.len.saturating_sub(done)) as f64 } else { 0.0 };
        eprintln!(
            "{}: {done}/{} {} ({:.0}%), {elapsed:.1} s elapsed, about {left:.0} s left",
            self.what,
            self.len,
            self.unit,
            100.0 * done as f64 / self.len.max(1) as f64
        );
    }

    /// The job is over: the bar goes.
    pub(crate) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
