//! The evaluation protocols' events ([`npr_pipeline::protocol::ProtocolEvent`]) on the terminal:
//! notes as lines on stdout, trainings as a [`TrainBar`], counted work (poses evaluated, α steps)
//! as a bar, all hidden with `quiet`.

use indicatif::ProgressBar;
use npr_pipeline::protocol::ProtocolEvent;

use crate::train::TrainBar;

/// What the terminal shows of a running protocol.
#[derive(Debug)]
pub struct ProtocolBars {
    quiet: bool,
    training: Option<TrainBar>,
    count: Option<ProgressBar>,
}

impl ProtocolBars {
    /// Bars unless `quiet` (notes are printed either way).
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            training: None,
            count: None,
        }
    }

    /// Shows `event`: the callback of the protocols.
    pub fn update(&mut self, event: ProtocolEvent<'_>) {
        match event {
            ProtocolEvent::Note(line) => println!("{line}"),
            ProtocolEvent::TrainingStarted { step, steps } => {
                self.training = Some(TrainBar::at(step, steps, !self.quiet, true));
            }
            ProtocolEvent::Training(progress) => {
                if let Some(bar) = &self.training {
                    bar.update(progress);
                }
            }
            ProtocolEvent::CountStarted { total } => {
                self.count = Some(if self.quiet {
                    ProgressBar::hidden()
                } else {
                    ProgressBar::new(total)
                });
            }
            ProtocolEvent::Counted { done } => {
                if let Some(bar) = &self.count {
                    bar.set_position(done);
                }
            }
            ProtocolEvent::Finished => {
                if let Some(bar) = self.training.take() {
                    bar.finish();
                }
                if let Some(bar) = self.count.take() {
                    bar.finish_and_clear();
                }
            }
        }
    }
}
