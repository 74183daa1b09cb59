//! The training log `train-log.jsonl`: one [`LogLine`] per evaluation, appended in one write,
//! and cut back to a checkpoint's step when a run resumes, so a resumed run's log equals an
//! uninterrupted one's.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::eval::EvalReport;
use crate::{PipelineError, Result};

/// One line of `train-log.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogLine {
    /// Steps done.
    pub step: u64,
    /// Passes over the training poses done (fractional).
    pub epoch: f64,
    /// Learning rate of the last step.
    pub lr: f64,
    /// Mean training loss since the previous line (MSE per coordinate, unit-cube frame).
    pub train_loss: f64,
    /// The evaluation, when there is held-out data.
    pub eval: Option<EvalReport>,
    /// The evaluation on out-of-distribution poses, when there are some.
    #[serde(default)]
    pub out_of_distribution: Option<EvalReport>,
    /// Seconds of training so far (over all resumed runs, evaluation excluded).
    pub train_seconds: f64,
}

/// Appends `line` to the log at `path` (created if missing).
pub(super) fn append(path: &Path, line: &LogLine) -> Result<()> {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(PipelineError::io(path))?;
    let mut text = serde_json::to_string(line).map_err(PipelineError::json(path))?;
    text.push('\n');
    // One write: a kill leaves the line whole or cut short, never split across writes.
    file.write_all(text.as_bytes())
        .map_err(PipelineError::io(path))
}

/// Drops the lines of the log at `path` past `step` (written after the checkpoint a resumed
/// run starts from) and a last line cut short by a kill during its append. The log is
/// rewritten atomically, so a kill here loses nothing either.
pub(super) fn truncate(path: &Path, step: u64) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).map_err(PipelineError::io(path))?;
    let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
    let mut kept = String::new();
    for line in complete.lines().filter(|l| !l.trim().is_empty()) {
        let parsed: LogLine = serde_json::from_str(line).map_err(PipelineError::json(path))?;
        if parsed.step <= step {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    if kept == text {
        return Ok(());
    }
    Ok(npr_fs::write_bytes_atomically(path, kept.as_bytes())?)
}

/// The last complete line of the log at `path`, if any.
pub(super) fn last(path: &Path) -> Result<Option<LogLine>> {
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).map_err(PipelineError::io(path))?;
    let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
    complete
        .lines()
        .rfind(|l| !l.trim().is_empty())
        .map(|line| serde_json::from_str(line).map_err(PipelineError::json(path)))
        .transpose()
}

/// One evaluation as a line of text (PMD ×10⁻³ in unit-cube frames).
pub fn describe(line: &LogLine) -> String {
    let mut s = format!(
        "step {:>6}  epoch {:>6.2}  lr {:.2e}  train loss {:.3e}",
        line.step, line.epoch, line.lr, line.train_loss
    );
    if let Some(eval) = &line.eval {
        s.push_str(&format!(
            "  held-out PMD {:.4}e-3",
            eval.reconstruction.pmd * 1e3
        ));
        if !eval.targets.is_empty() {
            s.push_str(&format!(
                "  transfer PMD {:.4}e-3 (no transfer {:.4}e-3)",
                eval.transfer().pmd * 1e3,
                eval.no_transfer().pmd * 1e3
            ));
        }
    }
    if let Some(ood) = &line.out_of_distribution {
        s.push_str(&format!(
            "  out-of-distribution PMD {:.4}e-3",
            ood.reconstruction.pmd * 1e3
        ));
        if !ood.targets.is_empty() {
            s.push_str(&format!(" (transfer {:.4}e-3)", ood.transfer().pmd * 1e3));
        }
    }
    s
}
