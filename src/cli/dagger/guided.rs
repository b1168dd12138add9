//! `sudav dagger --sim|--drone IP --pilot keyboard|joystick`: the DAgger loop with a person at
//! the terminal, who flies iteration 0 (the `record` cockpit) and relabels every flight of the
//! model (the `relabel` terminal); the loop itself is `sudav::app::guided`.

use super::Args;
use crate::cli::drone_flight;
use crate::cli::keys::TerminalKeys;
use crate::cli::out::{self, outln, warnln};
use crate::cli::record::{self, PilotKind};
use crate::cli::relabel::{self, Ui};
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;
use sudav::app::drone_flight::{ModelPilot, Options as DroneOptions, Report as DroneReport};
use sudav::app::guided::{self, Event, GuidedOptions, GuidedRow, Person};
use sudav::flight::{Ending, Recorder, Vehicle};
use sudav::keys::{Key, KeyKind, KeySource};
use sudav::policy::{ComposedPolicy, Joystick};
use sudav::relabel::{DEFAULT_DISAGREEMENT, DEFAULT_FPS};
use sudav::session::Session;

/// The person at this terminal.
struct TerminalPerson {
    kind: PilotKind,
    /// `--window`: the person's drone flights in an OpenCV window.
    window: bool,
    dt: Duration,
    ui: Ui,
}

fn terminal_error(e: anyhow::Error) -> sudav::Error {
    sudav::Error::Terminal(format!("{e:#}"))
}

impl Person for TerminalPerson {
    fn fly(
        &mut self,
        vehicle: &mut dyn Vehicle,
        recorder: &mut dyn Recorder,
    ) -> sudav::Result<(Ending, usize)> {
        record::fly_person(vehicle, recorder, self.kind, self.dt).map_err(terminal_error)
    }

    fn relabel(&mut self, session: &Session, model: &ComposedPolicy) -> sudav::Result<()> {
        let mut joystick = match self.kind {
            PilotKind::Joystick => Some(Joystick::open()?),
            _ => None,
        };
        relabel::interactive(session, model.clone().into(), &self.ui, joystick.as_mut())
            .map(|_| ())
            .map_err(terminal_error)
    }

    fn fly_drone(
        &mut self,
        flight: &DroneOptions,
        model: Option<&mut ModelPilot>,
    ) -> sudav::Result<DroneReport> {
        wait_for_takeoff()?;
        let report = match model {
            Some(pilot) => crate::cli::fly::drone::view_factory(self.window).and_then(|view| {
                // The person watches the model's flight as `fly --drone` shows it.
                pilot.set_view(Some(view));
                drone_flight::fly(flight, pilot)
            }),
            None => record::drone::person_pilot(self.kind, self.window)
                .and_then(|mut pilot| drone_flight::fly(flight, &mut pilot)),
        }
        .map_err(terminal_error)?;
        drone_flight::print_summary(&report, false).map_err(terminal_error)?;
        Ok(report)
    }
}

/// Waits for Enter before a take-off (the person may be walking the drone to its start); q,
/// Esc or Ctrl-C stop the run there, to be resumed.
fn wait_for_takeoff() -> sudav::Result<()> {
    // Raw mode before the prompt: a key pressed once it shows is read as that key (in cooked
    // mode the terminal would turn Enter into a line feed first).
    crossterm::terminal::enable_raw_mode()
        .map_err(|e| sudav::Error::Terminal(format!("cannot set the terminal to raw mode: {e}")))?;
    if let Err(e) = drone_flight::say(
        true,
        "Enter takes off; q stops the run here (--resume goes on from here)",
    ) {
        let _ = crossterm::terminal::disable_raw_mode();
        return Err(e);
    }
    let key = loop {
        match TerminalKeys.next_key(Duration::from_millis(200)) {
            Ok(Some(k)) if k.kind == KeyKind::Press => match k.key {
                Key::Enter => break Ok(()),
                // A line feed typed before raw mode (Ctrl-J) is an Enter too.
                Key::Char('j') if k.ctrl => break Ok(()),
                Key::Char('q') | Key::Esc => break Err(()),
                Key::Char('c') if k.ctrl => break Err(()),
                _ => {}
            },
            Ok(_) => {}
            Err(e) => {
                let _ = crossterm::terminal::disable_raw_mode();
                return Err(e);
            }
        }
    };
    let _ = crossterm::terminal::disable_raw_mode();
    key.map_err(|()| sudav::Error::Stopped("stopped before the take-off".into()))
}

/// The options of the flags given, over `base`.
fn options(args: &Args, base: &GuidedOptions, kind: PilotKind) -> anyhow::Result<GuidedOptions> {
    let mut o = base.clone();
    o.device = match kind {
        PilotKind::Joystick => "joystick",
        _ => "keyboard",
    }
    .into();
    o.drone = args.drone.is_some();
    if o.drone && args.iterations.is_none() && args.resume.is_none() {
        // One flight per iteration: as many iterations as the simulator's flights.
        o.iterations = 5;
    }
    if let Some(n) = args.iterations {
        o.iterations = n;
    }
    if let Some(n) = args.train_forests {
        o.train_forests = usize::try_from(n)?;
    }
    if let Some(s) = args.seed {
        o.seed = s;
    }
    if let Some(k) = args.keep_every {
        o.keep_every = usize::try_from(k)?;
    }
    if let Some(m) = args.landmarks {
        o.landmarks = (m > 0).then_some(m);
    }
    if let Some(g) = args.hold_gain {
        if g <= 0.0 {
            bail!("--hold-gain {g}: the guided loop fits a joint policy, which needs a gain > 0");
        }
        o.hold.gain_per_rad = g;
    }
    if let Some(l) = args.lambda {
        o.lambda = (l > 0.0).then_some(l);
    }
    if let Some(g) = args.gamma_scale {
        o.gamma_scale = g;
    }
    if let Some(g) = args.avoid_gain {
        o.avoid_gain = g;
    }
    o.sim = super::sim_settings(args, o.sim)?;
    if args.threads > 0 {
        o.threads = args.threads;
    }
    Ok(o)
}

fn header() -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>7} {:>8} {:>7} {:>7} {:>7}",
        "iter", "frames", "labels", "changed", "trained", "dist m", "collis.", "stopped", "time s"
    )
}

fn row(r: &GuidedRow) -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>7} {:>8.1} {:>7} {:>7} {:>7.1}",
        r.iteration,
        r.frames,
        r.labels,
        r.changed,
        r.trained,
        r.distance_m,
        r.collisions,
        r.interventions,
        r.seconds
    )
}

/// Runs the guided loop.
pub fn run(args: &Args, kind: PilotKind) -> anyhow::Result<()> {
    if kind == PilotKind::Expert {
        bail!("--pilot expert: the unattended loop is `sudav dagger --sim` without --pilot");
    }
    if !std::io::stdout().is_terminal() || !std::io::stdin().is_terminal() {
        bail!(
            "dagger --pilot {kind:?} needs a terminal (without --pilot the loop runs unattended)"
        );
    }
    let (out, base) = match &args.resume {
        Some(dir) => {
            let Some(saved) = guided::saved_options(dir)? else {
                bail!(
                    "{} holds no guided run to resume (no options.json): start one with -o",
                    dir.display()
                );
            };
            (dir.clone(), saved)
        }
        None => {
            let out = args
                .output
                .clone()
                .unwrap_or_else(|| PathBuf::from("dagger-out"));
            if args.overwrite {
                guided::clear(&out)
                    .with_context(|| format!("clearing the run in {}", out.display()))?;
            } else if guided::holds_run(&out) {
                bail!(
                    "{} already holds a DAgger run: continue it with --resume {0} or start over \
                     with --overwrite",
                    out.display()
                );
            }
            (out, GuidedOptions::default())
        }
    };
    let opts = options(args, &base, kind)?;
    let drone = match args.drone {
        Some(ip) => Some(drone_flight::options(args.ports.config(ip), &args.flight)?),
        None => None,
    };
    let mut person = TerminalPerson {
        kind,
        window: args.flight.window,
        dt: Duration::from_secs_f64(opts.sim.vehicle.dt_s),
        ui: Ui {
            fps: DEFAULT_FPS,
            disagree: DEFAULT_DISAGREEMENT,
            window: false,
        },
    };
    outln!("{}", header());
    // A closed stdout is remembered and reported at the end (the events cannot fail).
    let mut closed: Option<anyhow::Error> = None;
    let mut on_event = |event: Event| match event {
        Event::Phase { iteration, what } => warnln!("[iteration {iteration}] {what}"),
        Event::Iteration(r) => {
            if closed.is_none() {
                if let Err(e) = out::stdout_line(format_args!("{}", row(r))) {
                    closed = Some(e);
                }
            }
        }
    };
    match guided::run(&opts, &out, &mut person, drone.as_ref(), &mut on_event) {
        Ok(_) => {}
        Err(sudav::Error::Stopped(what)) => {
            // Asked for, so not an error: the run waits in its directory.
            outln!(
                "{what}: `sudav dagger --drone IP --pilot {} --resume {}` goes on from here",
                opts.device,
                out.display()
            );
            return Ok(());
        }
        Err(e) => {
            return Err(
                anyhow::Error::new(e).context(format!("guided dagger run in {}", out.display()))
            )
        }
    }
    if let Some(e) = closed {
        return Err(e);
    }
    outln!("wrote {}/report.json", out.display());
    Ok(())
}
