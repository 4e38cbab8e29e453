//! Progress bars (indicatif) driven by the pipeline's events; warnings are printed above the
//! bar, in the CLI's words (settings fields as flags).

use crate::args::cli_message;
use indicatif::{ProgressBar, ProgressStyle};
use radiosity::pipeline::Event;
use std::sync::Mutex;

/// A progress bar driven by pipeline events.
pub struct Progress {
    bar: Mutex<Option<ProgressBar>>,
}

impl Progress {
    /// No bar yet.
    pub fn new() -> Self {
        Progress {
            bar: Mutex::new(None),
        }
    }

    /// Handles one pipeline event.
    pub fn event(&self, e: Event) {
        let mut bar = self.bar.lock().unwrap();
        match e {
            Event::Stage { name, total } => {
                if let Some(b) = bar.take() {
                    b.finish();
                }
                let b = if total > 0 {
                    ProgressBar::new(total).with_style(
                        ProgressStyle::with_template(
                            "{prefix:>13} [{bar:40}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
                        )
                        .unwrap()
                        .progress_chars("=> "),
                    )
                } else {
                    ProgressBar::new_spinner().with_style(
                        ProgressStyle::with_template("{prefix:>13} {spinner} {msg} ({elapsed})")
                            .unwrap(),
                    )
                };
                b.set_prefix(name);
                b.enable_steady_tick(std::time::Duration::from_millis(120));
                *bar = Some(b);
            }
            Event::Advance(d) => {
                if let Some(b) = bar.as_ref() {
                    b.set_position(d);
                }
            }
            Event::Residual(it, r) => {
                if let Some(b) = bar.as_ref() {
                    b.set_message(format!("iteration {it}, residual {r:.2e}"));
                }
            }
            Event::Status(m) => {
                if let Some(b) = bar.as_ref() {
                    b.set_message(m);
                }
            }
            Event::Warning(w) => {
                let line = format!("warning: {}", cli_message(&w));
                // suspend() also prints when the bar is hidden (stderr not a terminal).
                match bar.as_ref() {
                    Some(b) => b.suspend(|| eprintln!("{line}")),
                    None => eprintln!("{line}"),
                }
            }
        }
    }
    /// Ends the current bar.
    pub fn finish(&self) {
        if let Some(b) = self.bar.lock().unwrap().take() {
            b.finish();
        }
    }
}
