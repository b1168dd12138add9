//! The heading of each frame of a session as its flight's policy saw it, so that a policy with a
//! heading hold gives a recorded frame the command it flew (`relabel`, `predict --as-flown`):
//! the simulator's pose heading (`flown.csv`), or on a drone session the navdata psi of
//! `navdata.csv` less the psi of the first frame that has one (as `fly --drone` gives it to the
//! policy, to the CSV's 0.001 degree). [`AsFlown`] gives each frame the policy's command at
//! that heading.

use crate::drone::navlog::NAVDATA_FILE;
use crate::policy::ModelPolicy;
use crate::session::csvline;
use crate::session::Session;
use crate::{Error, Result};

/// The command a policy flies at each frame of a session, at the heading of the frame
/// ([`session_headings`]), computed once per frame when first asked for.
pub struct AsFlown<'a> {
    session: &'a Session,
    policy: ModelPolicy,
    headings: Vec<Option<f64>>,
    cache: Vec<Option<Result<f32>>>,
}

impl<'a> AsFlown<'a> {
    /// The commands of `policy` over `session` (reads the session's headings).
    pub fn new(session: &'a Session, policy: ModelPolicy) -> Result<AsFlown<'a>> {
        let headings = session_headings(session)?;
        let cache = (0..session.frame_count()).map(|_| None).collect();
        Ok(AsFlown {
            session,
            policy,
            headings,
            cache,
        })
    }

    /// The heading of frame `i`, where the session knows it.
    pub fn heading(&self, i: usize) -> Option<f64> {
        self.headings.get(i).copied().flatten()
    }

    /// How many frames have a heading.
    pub fn frames_with_heading(&self) -> usize {
        self.headings.iter().flatten().count()
    }

    /// The policy flown.
    pub fn policy(&self) -> &ModelPolicy {
        &self.policy
    }

    /// The command of frame `i` (its frame decoded and its features extracted the first time):
    /// the avoidance model plus the gated heading hold at the frame's heading, clamped.
    pub fn command(&mut self, i: usize) -> Result<f32> {
        if i >= self.cache.len() {
            return Err(Error::invalid(
                "frame",
                format!("{i}: the session has {} frames", self.cache.len()),
            ));
        }
        if self.cache[i].is_none() {
            let heading = self.heading(i);
            let v = self
                .session
                .load_frame(i)
                .and_then(|f| self.policy.command_of(&f, heading));
            self.cache[i] = Some(v);
        }
        match &self.cache[i] {
            Some(Ok(v)) => Ok(*v),
            Some(Err(e)) => Err(Error::invalid("frame", format!("{i}: {e}"))),
            None => Err(Error::invalid("frame", format!("{i}: not computed"))),
        }
    }
}

/// One heading per frame of `session`, radians, positive to the right (`None` where the
/// session does not know it: video imports, drone frames without demo navdata).
///
/// Errors name the file and line: a `navdata.csv` without the `frame` and `psi_deg` columns, a
/// row with too few fields or an unparsable number (a torn last line is skipped).
pub fn session_headings(session: &Session) -> Result<Vec<Option<f64>>> {
    let flown = session.flown();
    if flown.iter().any(|r| r.pose.is_some()) {
        return Ok(flown
            .iter()
            .map(|r| r.pose.map(|p| p.heading_rad))
            .collect());
    }
    match navdata_columns(session, &["psi_deg"])? {
        Some(mut columns) => Ok(headings_from_psi(&columns.remove(0))),
        None => Ok(vec![None; session.frame_count()]),
    }
}

/// The distance a session flew forward, metres: the simulator's x from the first frame to the
/// last, or on a drone session the navdata forward speed `vx_mps` integrated over the frames'
/// `t_s` (`None` when the session knows neither).
pub fn session_distance_m(session: &Session) -> Result<Option<f64>> {
    let flown = session.flown();
    if let (Some(a), Some(b)) = (
        flown.first().and_then(|r| r.pose),
        flown.last().and_then(|r| r.pose),
    ) {
        return Ok(Some(b.x_m - a.x_m));
    }
    let Some(columns) = navdata_columns(session, &["t_s", "vx_mps"])? else {
        return Ok(None);
    };
    let mut known = columns[0]
        .iter()
        .zip(&columns[1])
        .filter_map(|(t, v)| Some((t.as_ref()?, v.as_ref()?)));
    let Some(mut last) = known.next() else {
        return Ok(None);
    };
    let mut distance_m = 0.0;
    for (t, v) in known {
        // Trapezoids between consecutive frames with both values.
        distance_m += 0.5 * (v + last.1) * (t - last.0);
        last = (t, v);
    }
    Ok(Some(distance_m))
}

/// The values of `names` in the session's `navdata.csv`, one per frame (`None` where a frame has
/// no row or an empty field); `None` when the session has no `navdata.csv`.
fn navdata_columns(session: &Session, names: &[&str]) -> Result<Option<Vec<Vec<Option<f64>>>>> {
    let n = session.frame_count();
    let path = session.dir().join(NAVDATA_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let (header, lines) = csvline::split(&path, &text)?;
    let column = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| {
            Error::parse(
                &path,
                1,
                format!("no `{name}` column in `{}`", header.join(",")),
            )
        })
    };
    let frame_col = column("frame")?;
    let cols = names
        .iter()
        .map(|c| column(c))
        .collect::<Result<Vec<_>>>()?;
    let mut values: Vec<Vec<Option<f64>>> = vec![vec![None; n]; names.len()];
    let mut row = vec![None; names.len()];
    for l in lines {
        let parsed = (|| -> Result<usize> {
            let get = |c: usize| {
                l.fields.get(c).copied().ok_or_else(|| {
                    Error::parse(&path, l.number, format!("expected {} fields", header.len()))
                })
            };
            let frame: usize = csvline::parse_field(&path, l.number, "frame", get(frame_col)?)?;
            for ((slot, &c), name) in row.iter_mut().zip(&cols).zip(names) {
                *slot = match get(c)? {
                    "" => None,
                    v => Some(csvline::parse_finite(&path, l.number, name, v)?),
                };
            }
            Ok(frame)
        })();
        match parsed {
            Ok(frame) if frame < n => {
                for (column, v) in values.iter_mut().zip(&row) {
                    column[frame] = *v;
                }
            }
            Ok(_) => {}
            Err(_) if l.unterminated => {}
            Err(e) => return Err(e),
        }
    }
    Ok(Some(values))
}

/// Headings from navdata psi (degrees, clockwise positive), relative to the first known one and
/// wrapped to `(-pi, pi]`.
pub fn headings_from_psi(psi_deg: &[Option<f64>]) -> Vec<Option<f64>> {
    let reference = psi_deg.iter().flatten().next().copied();
    psi_deg
        .iter()
        .map(|p| {
            let (p, r) = (p.as_ref()?, reference?);
            Some(crate::geometry::wrap_pi((p - r).to_radians()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn psi_relative_to_the_first_known_and_wrapped() {
        let h = headings_from_psi(&[None, Some(170.0), Some(180.0), Some(-170.0), Some(80.0)]);
        assert_eq!(h[0], None);
        assert_eq!(h[1], Some(0.0));
        assert!((h[2].unwrap() - 10f64.to_radians()).abs() < 1e-12);
        // -170 is 20 degrees clockwise of 170, across the +-180 seam.
        assert!((h[3].unwrap() - 20f64.to_radians()).abs() < 1e-12);
        assert!((h[4].unwrap() + PI / 2.0).abs() < 1e-12);
    }
}
