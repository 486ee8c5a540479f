//! The one-line progress view of a realtime run on a terminal
//! (`melfa_rv3sb_pg70  state grasp  t=4.21 s  overruns 0`), redrawn a few
//! times a second with `\r` from a thread of its own and cleared at the end.
//!
//! The control thread only stores a few atomics a tick (in the run's
//! [`Monitor`]); all the formatting and writing happen here, off the control
//! thread.

use std::{
    io::Write,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::Duration,
};

use super::monitor::Monitor;

/// How often the line is redrawn.
const REDRAW: Duration = Duration::from_millis(200);

/// The longest line drawn, in characters: longer ones are cut (a line that
/// wraps could not be redrawn in place).
pub const MAX_WIDTH: usize = 79;

/// The status line: platform, state, simulated time and overruns, at most
/// 79 characters (`MAX_WIDTH`).
pub fn status_line(platform: &str, state: &str, time_s: f64, overruns: u64) -> String {
    let line = format!("{platform}  state {state}  t={time_s:.2} s  overruns {overruns}");
    if line.chars().count() <= MAX_WIDTH {
        return line;
    }
    let mut short: String = line.chars().take(MAX_WIDTH - 1).collect();
    short.push('…');
    short
}

/// The view's thread; [`StatusView::finish`] stops it and clears the line.
pub(super) struct StatusView {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

/// Starts redrawing the status line of `platform` on `out` from `monitor`
/// (`states` names the state indices). `None` if no thread can be started:
/// the run goes on without the view.
pub(super) fn start(
    mut out: Box<dyn Write + Send>,
    platform: String,
    states: Vec<String>,
    progress: Arc<Monitor>,
) -> Option<StatusView> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::Builder::new()
        .name("eima-status".to_owned())
        .spawn(move || {
            loop {
                let state = progress.state.load(Ordering::Relaxed);
                let time = progress.time_s();
                let overruns = progress.overruns.load(Ordering::Relaxed);
                let name = states.get(state).map_or("?", String::as_str);
                // `\r`, the line, then erase to the end of the line (a
                // shorter line leaves nothing of the last one behind).
                let line = status_line(&platform, name, time, overruns);
                let _ = write!(out, "\r{line}\x1b[K").and_then(|()| out.flush());
                std::thread::park_timeout(REDRAW);
                if s.load(Ordering::Acquire) {
                    break;
                }
            }
            let _ = write!(out, "\r\x1b[K").and_then(|()| out.flush());
        })
        .ok()?;
    Some(StatusView { stop, handle: Some(handle) })
}

impl StatusView {
    /// Stops the view and clears its line.
    pub fn finish(mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;

    #[test]
    fn the_line_names_platform_state_time_and_overruns() {
        assert_eq!(
            status_line("melfa_rv3sb_pg70", "grasp", 4.2099, 0),
            "melfa_rv3sb_pg70  state grasp  t=4.21 s  overruns 0"
        );
        assert_eq!(status_line("p", "s", 0.0, 12), "p  state s  t=0.00 s  overruns 12");
        let long = status_line("p", &"é".repeat(200), 1.0, 0);
        assert_eq!(long.chars().count(), MAX_WIDTH);
        assert!(long.ends_with('…') && !long.contains('\r') && !long.contains('\n'));
    }

    /// A writer the test can read back.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_view_redraws_in_place_and_clears_at_the_end() {
        let out = Shared::default();
        let progress = Arc::new(Monitor::new(0));
        let enter = |state| progress.enter(super::super::monitor::Visit { state, via: None, at: 0.0 });
        enter(1);
        progress.progress(0, 2.5, 3);
        let view = start(Box::new(out.clone()), "plat".into(), vec!["a".into(), "b".into()], progress.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        enter(0);
        progress.progress(1, 2.75, 4);
        std::thread::sleep(REDRAW + Duration::from_millis(150));
        view.finish();
        let text = String::from_utf8(out.0.lock().unwrap().clone()).unwrap();
        assert!(text.starts_with("\rplat  state b  t=2.50 s  overruns 3\x1b[K"), "{text:?}");
        assert!(text.contains("\rplat  state a  t=2.75 s  overruns 4\x1b[K"), "{text:?}");
        assert!(text.ends_with("\r\x1b[K"), "{text:?}");
        assert!(!text.contains('\n'), "{text:?}");
    }
}
