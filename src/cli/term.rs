//! The terminal of the interactive commands (`record`, `relabel`): raw mode and the alternate
//! screen for as long as a [`Terminal`] lives (restored on drop and on panic), and whole-screen
//! redraws of text lines (from `crate::tui`).

use crossterm::{cursor, execute, terminal};
use std::io::{self, Write};
use std::sync::Once;

/// Raw mode + alternate screen + hidden cursor until dropped.
pub struct Terminal {
    out: io::Stdout,
    buf: Vec<u8>,
    /// Raw mode was already on (the drone flight's keys): it stays on after the drop.
    was_raw: bool,
}

static PANIC_HOOK: Once = Once::new();

/// Puts the terminal back the way it was (safe to call more than once).
pub fn restore() {
    let _ = terminal::disable_raw_mode();
    let _ = execute!(io::stdout(), cursor::Show, terminal::LeaveAlternateScreen);
}

impl Terminal {
    /// Takes over the terminal; a panic while it is held restores the terminal before the panic
    /// message is printed.
    pub fn enter() -> anyhow::Result<Terminal> {
        PANIC_HOOK.call_once(|| {
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                restore();
                previous(info);
            }));
        });
        let was_raw = terminal::is_raw_mode_enabled().unwrap_or(false);
        terminal::enable_raw_mode()?;
        let mut out = io::stdout();
        if let Err(e) = execute!(out, terminal::EnterAlternateScreen, cursor::Hide) {
            restore();
            return Err(e.into());
        }
        Ok(Terminal {
            out,
            buf: Vec::new(),
            was_raw,
        })
    }

    /// The terminal's size in (columns, rows); 80 x 24 when it cannot be asked.
    pub fn size() -> (usize, usize) {
        terminal::size().map_or((80, 24), |(c, r)| (usize::from(c), usize::from(r)))
    }

    /// Redraws the screen with `lines` from the top-left corner, clearing what is left over.
    pub fn draw<S: AsRef<str>>(&mut self, lines: &[S]) -> io::Result<()> {
        self.buf.clear();
        self.buf.extend_from_slice(b"\x1b[H");
        for (i, line) in lines.iter().enumerate() {
            if i > 0 {
                self.buf.extend_from_slice(b"\r\n");
            }
            self.buf.extend_from_slice(line.as_ref().as_bytes());
            self.buf.extend_from_slice(b"\x1b[0m\x1b[K");
        }
        self.buf.extend_from_slice(b"\x1b[J");
        self.out.write_all(&self.buf)?;
        self.out.flush()
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        if self.was_raw {
            // Whoever turned raw mode on turns it off (the drone flight, after the landing).
            let _ = execute!(io::stdout(), cursor::Show, terminal::LeaveAlternateScreen);
        } else {
            restore();
        }
    }
}
