//! AT commands (UDP 5556): the typed command set, its exact text encoding, datagram packing and a
//! tolerant, quote-aware parser for the emulator (protocol doc §§2-3, vectors §9.1).

use std::fmt::Write as _;

/// REF base value: land / idle (bits 18, 20, 22, 24 and 28 set, SDK style).
pub const REF_BASE: u32 = 290_717_696;
/// REF bit 8: emergency toggle ("select").
pub const REF_EMERGENCY_BIT: u32 = 1 << 8;
/// REF bit 9: take off / stay in the air ("start").
pub const REF_TAKEOFF_BIT: u32 = 1 << 9;
/// REF value that takes off (base + bit 9).
pub const REF_TAKEOFF: u32 = REF_BASE | REF_TAKEOFF_BIT;
/// REF value that toggles the emergency state while landed (base + bit 8).
pub const REF_EMERGENCY: u32 = REF_BASE | REF_EMERGENCY_BIT;
/// The drone rejects whole datagrams longer than this.
pub const MAX_DATAGRAM: usize = 1024;
/// PCMD flag bit 0: apply the four values (0 = hover).
pub const PCMD_PROGRESSIVE: i32 = 1;
/// PCMD flag bit 1: combined yaw.
pub const PCMD_COMBINED_YAW: i32 = 1 << 1;
/// PCMD_MAG flag bit 2: absolute control with psi.
pub const PCMD_ABSOLUTE: i32 = 1 << 2;
/// CTRL mode 4: send the configuration dump on TCP 5559.
pub const CTRL_GET_CONFIG: i32 = 4;
/// CTRL mode 5: clear the ACK bit (state bit 6).
pub const CTRL_ACK: i32 = 5;
/// CTRL mode 6: send the custom configuration list.
pub const CTRL_GET_CUSTOM_CONFIG: i32 = 6;

/// One AT command without its sequence number.
#[derive(Clone, Debug, PartialEq)]
pub enum AtCommand {
    /// `REF=seq,input`: take-off / land / emergency bit field.
    Ref {
        /// The input bit field (see [`REF_BASE`], [`REF_TAKEOFF`], [`REF_EMERGENCY`]).
        input: u32,
    },
    /// `PCMD=seq,flag,roll,pitch,gaz,yaw`: progressive movement (flag 0 = hover).
    Pcmd {
        /// Flag bits ([`PCMD_PROGRESSIVE`], [`PCMD_COMBINED_YAW`]).
        flag: i32,
        /// Roll in [-1, 1], negative = move left.
        roll: f32,
        /// Pitch in [-1, 1], negative = nose down = forward.
        pitch: f32,
        /// Vertical speed in [-1, 1], negative = descend.
        gaz: f32,
        /// Yaw rate in [-1, 1], positive = clockwise (right).
        yaw: f32,
    },
    /// `PCMD_MAG=seq,flag,roll,pitch,gaz,yaw,psi,psi_accuracy`: PCMD plus the controller compass.
    PcmdMag {
        /// Flag bits (adds [`PCMD_ABSOLUTE`]).
        flag: i32,
        /// Roll in [-1, 1].
        roll: f32,
        /// Pitch in [-1, 1].
        pitch: f32,
        /// Vertical speed in [-1, 1].
        gaz: f32,
        /// Yaw rate in [-1, 1].
        yaw: f32,
        /// Controller heading, -1..1 for -180..180 degrees.
        psi: f32,
        /// Accuracy of psi.
        psi_accuracy: f32,
    },
    /// `FTRIM=seq`: flat trim, on the ground only.
    Ftrim,
    /// `CONFIG=seq,"key","value"`: set one configuration key.
    Config {
        /// `section:key`.
        key: String,
        /// The value as text.
        value: String,
    },
    /// `CONFIG_IDS=seq,"session","profile","application"`: identifies the next CONFIG.
    ConfigIds {
        /// Session id (8 hex digits).
        session: String,
        /// Profile id (8 hex digits).
        profile: String,
        /// Application id (8 hex digits).
        application: String,
    },
    /// `CTRL=seq,mode,arg`: control-thread request ([`CTRL_ACK`], [`CTRL_GET_CONFIG`], ...).
    Ctrl {
        /// The control mode.
        mode: i32,
        /// The second argument (0; absent in some clients' `CTRL=seq,0`).
        arg: i32,
    },
    /// `COMWDG=seq`: reset the communication watchdog.
    Comwdg,
    /// `CALIB=seq,device`: calibrate a device (0 = magnetometer), in flight only.
    Calib {
        /// The device (0 = magnetometer).
        device: i32,
    },
    /// `LED=seq,anim,freq,duration`: LED animation.
    Led {
        /// Animation id (§3.3).
        anim: i32,
        /// Frequency in Hz (sent as float bits).
        freq: f32,
        /// Duration in seconds.
        duration: i32,
    },
    /// `ANIM=seq,anim,duration`: flight animation.
    Anim {
        /// Animation id (§3.3).
        anim: i32,
        /// Duration.
        duration: i32,
    },
    /// Any other command (PMODE, MISC, ...): its name and raw arguments after the sequence.
    Other {
        /// The command name after `AT*`.
        name: String,
        /// The raw arguments (strings keep their quotes).
        args: Vec<String>,
    },
}

/// Why one AT command line could not be parsed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AtError {
    /// The line does not start with `AT*`.
    #[error("AT command without the AT* prefix: {0:?}")]
    NoPrefix(String),
    /// No `=` after the name, or a name with characters other than A-Z, 0-9, `_`.
    #[error("AT command with a bad name: {0:?}")]
    BadName(String),
    /// The sequence number is missing or not a decimal u32.
    #[error("AT command with a bad sequence number: {0:?}")]
    BadSequence(String),
    /// A known command with too few arguments.
    #[error("AT*{name} needs {needed} arguments, got {got}: {line:?}")]
    MissingArgument {
        /// The command name.
        name: String,
        /// How many arguments it needs after the sequence number.
        needed: usize,
        /// How many it had.
        got: usize,
        /// The line.
        line: String,
    },
    /// An argument that is not the integer or string it should be.
    #[error("AT*{name} argument {index} is not valid: {value:?}")]
    BadArgument {
        /// The command name.
        name: String,
        /// 1-based argument index after the sequence number.
        index: usize,
        /// The argument text.
        value: String,
    },
    /// A string argument whose closing quote is missing.
    #[error("AT command with an unterminated string: {0:?}")]
    UnterminatedString(String),
    /// A datagram longer than [`MAX_DATAGRAM`] bytes (the drone drops it whole).
    #[error("AT datagram of {0} bytes exceeds 1024")]
    TooLong(usize),
}

impl From<AtError> for crate::Error {
    fn from(err: AtError) -> Self {
        crate::Error::Link(err.to_string())
    }
}

/// A float argument as its IEEE-754 bit pattern read as i32 (0 for both zeros).
pub fn float_arg(x: f32) -> i32 {
    if x == 0.0 {
        0
    } else {
        x.to_bits() as i32
    }
}

/// The float whose bit pattern is the decimal i32 `text`, if it is one.
pub fn parse_float_arg(text: &str) -> Option<f32> {
    text.trim()
        .parse::<i32>()
        .ok()
        .map(|bits| f32::from_bits(bits as u32))
}

/// A string argument with the characters the protocol cannot carry (`"`, CR, LF, NUL) removed.
fn clean(text: &str) -> String {
    text.chars()
        .filter(|c| !matches!(c, '"' | '\r' | '\n' | '\0'))
        .collect()
}

/// Clamps a command value to [-1, 1] (NaN becomes 0).
fn unit(x: f32) -> f32 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(-1.0, 1.0)
    }
}

impl AtCommand {
    /// `PCMD` hover: flag 0, all zeros.
    pub fn hover() -> Self {
        AtCommand::Pcmd {
            flag: 0,
            roll: 0.0,
            pitch: 0.0,
            gaz: 0.0,
            yaw: 0.0,
        }
    }

    /// A progressive `PCMD` with every value clamped to [-1, 1]; all zero is [`AtCommand::hover`]
    /// (flag 0: a progressive command of zeros does not hold position, as ardrone_autonomy notes).
    pub fn pcmd(roll: f32, pitch: f32, gaz: f32, yaw: f32) -> Self {
        let (roll, pitch, gaz, yaw) = (unit(roll), unit(pitch), unit(gaz), unit(yaw));
        if [roll, pitch, gaz, yaw].iter().all(|v| *v == 0.0) {
            return AtCommand::hover();
        }
        AtCommand::Pcmd {
            flag: PCMD_PROGRESSIVE,
            roll,
            pitch,
            gaz,
            yaw,
        }
    }

    /// A `CONFIG` command; rejects keys or values the protocol cannot carry.
    pub fn config(key: &str, value: &str) -> crate::Result<Self> {
        for (what, text) in [("config key", key), ("config value", value)] {
            if text.chars().any(|c| matches!(c, '"' | '\r' | '\n' | '\0')) {
                return Err(crate::Error::invalid(
                    what,
                    format!("{text:?} contains a quote, CR, LF or NUL"),
                ));
            }
        }
        Ok(AtCommand::Config {
            key: key.to_string(),
            value: value.to_string(),
        })
    }

    /// The command name after `AT*`.
    pub fn name(&self) -> &str {
        match self {
            AtCommand::Ref { .. } => "REF",
            AtCommand::Pcmd { .. } => "PCMD",
            AtCommand::PcmdMag { .. } => "PCMD_MAG",
            AtCommand::Ftrim => "FTRIM",
            AtCommand::Config { .. } => "CONFIG",
            AtCommand::ConfigIds { .. } => "CONFIG_IDS",
            AtCommand::Ctrl { .. } => "CTRL",
            AtCommand::Comwdg => "COMWDG",
            AtCommand::Calib { .. } => "CALIB",
            AtCommand::Led { .. } => "LED",
            AtCommand::Anim { .. } => "ANIM",
            AtCommand::Other { name, .. } => name,
        }
    }

    /// The exact command text with sequence number `seq`, terminated by CR.
    pub fn encode(&self, seq: u32) -> String {
        let mut s = String::with_capacity(48);
        self.encode_into(seq, &mut s);
        s
    }

    /// Appends the exact command text with sequence number `seq` (CR-terminated) to `out`.
    pub fn encode_into(&self, seq: u32, out: &mut String) {
        // Writing into a String cannot fail.
        let _ = write!(out, "AT*{}={}", self.name(), seq);
        let f = float_arg;
        let _ = match self {
            AtCommand::Ref { input } => write!(out, ",{input}"),
            AtCommand::Pcmd {
                flag,
                roll,
                pitch,
                gaz,
                yaw,
            } => {
                write!(
                    out,
                    ",{flag},{},{},{},{}",
                    f(*roll),
                    f(*pitch),
                    f(*gaz),
                    f(*yaw)
                )
            }
            AtCommand::PcmdMag {
                flag,
                roll,
                pitch,
                gaz,
                yaw,
                psi,
                psi_accuracy,
            } => write!(
                out,
                ",{flag},{},{},{},{},{},{}",
                f(*roll),
                f(*pitch),
                f(*gaz),
                f(*yaw),
                f(*psi),
                f(*psi_accuracy)
            ),
            AtCommand::Ftrim | AtCommand::Comwdg => Ok(()),
            AtCommand::Config { key, value } => {
                write!(out, ",\"{}\",\"{}\"", clean(key), clean(value))
            }
            AtCommand::ConfigIds {
                session,
                profile,
                application,
            } => write!(
                out,
                ",\"{}\",\"{}\",\"{}\"",
                clean(session),
                clean(profile),
                clean(application)
            ),
            AtCommand::Ctrl { mode, arg } => write!(out, ",{mode},{arg}"),
            AtCommand::Calib { device } => write!(out, ",{device}"),
            AtCommand::Led {
                anim,
                freq,
                duration,
            } => {
                write!(out, ",{anim},{},{duration}", f(*freq))
            }
            AtCommand::Anim { anim, duration } => write!(out, ",{anim},{duration}"),
            AtCommand::Other { args, .. } => {
                for a in args {
                    out.push(',');
                    out.extend(a.chars().filter(|c| !matches!(c, '\r' | '\n' | '\0')));
                }
                Ok(())
            }
        };
        out.push('\r');
    }
}

/// Numbers AT commands (from 1, one per command) and packs them into datagrams of at most
/// [`MAX_DATAGRAM`] bytes; a command never spans two datagrams.
#[derive(Clone, Debug)]
pub struct AtSequencer {
    next: u32,
}

impl Default for AtSequencer {
    fn default() -> Self {
        Self::new()
    }
}

impl AtSequencer {
    /// A sequencer whose first command gets number 1.
    pub fn new() -> Self {
        AtSequencer { next: 1 }
    }

    /// The number the next command will get.
    pub fn next_seq(&self) -> u32 {
        self.next
    }

    /// Restarts numbering at 1 (the drone always accepts 1).
    pub fn reset(&mut self) {
        self.next = 1;
    }

    /// Numbers `commands` in order and packs them into as few datagrams as fit.
    pub fn pack(&mut self, commands: &[AtCommand]) -> Vec<Vec<u8>> {
        let mut datagrams = Vec::new();
        let mut current = String::new();
        let mut one = String::new();
        for cmd in commands {
            one.clear();
            cmd.encode_into(self.next, &mut one);
            if one.len() > MAX_DATAGRAM {
                // Cannot be sent at all; skip it without consuming a number.
                continue;
            }
            self.next = self.next.wrapping_add(1).max(1);
            if current.len() + one.len() > MAX_DATAGRAM {
                datagrams.push(std::mem::take(&mut current).into_bytes());
            }
            current.push_str(&one);
        }
        if !current.is_empty() {
            datagrams.push(current.into_bytes());
        }
        datagrams
    }
}

/// Splits the arguments after `=` on commas outside double quotes.
fn split_args(text: &str, line: &str) -> Result<Vec<String>, AtError> {
    let mut args = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in text.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                cur.push(c);
            }
            ',' if !quoted => args.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    if quoted {
        return Err(AtError::UnterminatedString(line.to_string()));
    }
    args.push(cur);
    Ok(args)
}

/// Typed access to the arguments of one command line.
struct Args<'a> {
    name: &'a str,
    line: &'a str,
    args: &'a [String],
}

impl Args<'_> {
    fn need(&self, n: usize) -> Result<(), AtError> {
        // A trailing empty argument (`FTRIM=5,`) does not count.
        let got = self.args.iter().filter(|a| !a.trim().is_empty()).count();
        if got < n || self.args.len() < n {
            return Err(AtError::MissingArgument {
                name: self.name.to_string(),
                needed: n,
                got,
                line: self.line.to_string(),
            });
        }
        Ok(())
    }

    fn bad(&self, i: usize) -> AtError {
        AtError::BadArgument {
            name: self.name.to_string(),
            index: i + 1,
            value: self.args.get(i).cloned().unwrap_or_default(),
        }
    }

    fn int(&self, i: usize) -> Result<i32, AtError> {
        let text = self.args.get(i).map(|s| s.trim()).unwrap_or("");
        text.parse::<i32>()
            .or_else(|_| text.parse::<u32>().map(|v| v as i32))
            .map_err(|_| self.bad(i))
    }

    fn int_or_zero(&self, i: usize) -> Result<i32, AtError> {
        match self.args.get(i) {
            None => Ok(0),
            Some(s) if s.trim().is_empty() => Ok(0),
            Some(_) => self.int(i),
        }
    }

    fn float(&self, i: usize) -> Result<f32, AtError> {
        self.args
            .get(i)
            .and_then(|s| parse_float_arg(s))
            .ok_or_else(|| self.bad(i))
    }

    fn string(&self, i: usize) -> Result<String, AtError> {
        let text = self.args.get(i).map(|s| s.trim()).unwrap_or("");
        if text.len() >= 2 && text.starts_with('"') && text.ends_with('"') {
            Ok(text[1..text.len() - 1].to_string())
        } else {
            Err(self.bad(i))
        }
    }
}

/// Parses one command line (without its terminator) into its sequence number and command.
pub fn parse_command(line: &str) -> Result<(u32, AtCommand), AtError> {
    let rest = line
        .strip_prefix("AT*")
        .ok_or_else(|| AtError::NoPrefix(line.to_string()))?;
    let (name, tail) = rest
        .split_once('=')
        .ok_or_else(|| AtError::BadName(line.to_string()))?;
    if name.is_empty()
        || !name
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_')
    {
        return Err(AtError::BadName(line.to_string()));
    }
    let all = split_args(tail, line)?;
    let seq = all
        .first()
        .and_then(|s| s.trim().parse::<u32>().ok())
        .ok_or_else(|| AtError::BadSequence(line.to_string()))?;
    let args = Args {
        name,
        line,
        args: &all[1..],
    };
    let cmd = match name {
        "REF" => {
            args.need(1)?;
            AtCommand::Ref {
                input: args.int(0)? as u32,
            }
        }
        "PCMD" => {
            args.need(5)?;
            AtCommand::Pcmd {
                flag: args.int(0)?,
                roll: args.float(1)?,
                pitch: args.float(2)?,
                gaz: args.float(3)?,
                yaw: args.float(4)?,
            }
        }
        "PCMD_MAG" => {
            args.need(7)?;
            AtCommand::PcmdMag {
                flag: args.int(0)?,
                roll: args.float(1)?,
                pitch: args.float(2)?,
                gaz: args.float(3)?,
                yaw: args.float(4)?,
                psi: args.float(5)?,
                psi_accuracy: args.float(6)?,
            }
        }
        "FTRIM" => AtCommand::Ftrim,
        "COMWDG" => AtCommand::Comwdg,
        "CONFIG" => {
            args.need(2)?;
            AtCommand::Config {
                key: args.string(0)?,
                value: args.string(1)?,
            }
        }
        "CONFIG_IDS" => {
            args.need(3)?;
            AtCommand::ConfigIds {
                session: args.string(0)?,
                profile: args.string(1)?,
                application: args.string(2)?,
            }
        }
        "CTRL" => {
            args.need(1)?;
            AtCommand::Ctrl {
                mode: args.int(0)?,
                arg: args.int_or_zero(1)?,
            }
        }
        "CALIB" => {
            args.need(1)?;
            AtCommand::Calib {
                device: args.int(0)?,
            }
        }
        "LED" => {
            args.need(3)?;
            AtCommand::Led {
                anim: args.int(0)?,
                freq: args.float(1)?,
                duration: args.int(2)?,
            }
        }
        "ANIM" => {
            args.need(2)?;
            AtCommand::Anim {
                anim: args.int(0)?,
                duration: args.int(1)?,
            }
        }
        _ => AtCommand::Other {
            name: name.to_string(),
            args: all[1..].to_vec(),
        },
    };
    Ok((seq, cmd))
}

/// Parses a datagram: splits on CR, LF or CRLF, drops 0x00 bytes, skips empty lines, and parses
/// every command on its own (one bad command does not hide the others). A datagram longer than
/// [`MAX_DATAGRAM`] yields a single [`AtError::TooLong`], as the drone rejects it whole.
pub fn parse_datagram(bytes: &[u8]) -> Vec<Result<(u32, AtCommand), AtError>> {
    if bytes.len() > MAX_DATAGRAM {
        return vec![Err(AtError::TooLong(bytes.len()))];
    }
    let clean: Vec<u8> = bytes.iter().copied().filter(|&b| b != 0).collect();
    let text = String::from_utf8_lossy(&clean);
    text.split(['\r', '\n'])
        .filter(|l| !l.trim().is_empty())
        .map(parse_command)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_table_of_section_2() {
        let table: [(f32, i32); 12] = [
            (0.1, 1036831949),
            (-0.1, -1110651699),
            (0.25, 1048576000),
            (0.3, 1050253722),
            (0.5, 1056964608),
            (-0.5, -1090519040),
            (0.75, 1061158912),
            (-0.75, -1086324736),
            (-0.8, -1085485875),
            (1.0, 1065353216),
            (-1.0, -1082130432),
            (2.0, 1073741824),
        ];
        for (x, bits) in table {
            assert_eq!(float_arg(x), bits, "{x}");
            assert_eq!(parse_float_arg(&bits.to_string()), Some(x));
        }
        assert_eq!(float_arg(-0.0), 0);
        assert_eq!(float_arg(0.0), 0);
    }

    #[test]
    fn pcmd_clamps_and_hover_is_flag_zero() {
        assert_eq!(
            AtCommand::pcmd(0.0, -3.0, f32::NAN, 2.0).encode(1),
            "AT*PCMD=1,1,0,-1082130432,0,1065353216\r"
        );
        assert_eq!(AtCommand::hover().encode(4), "AT*PCMD=4,0,0,0,0,0\r");
        assert!(AtCommand::config("a\"b", "x").is_err());
    }

    #[test]
    fn all_zero_motion_is_sent_as_hover_with_flag_zero() {
        // SDK ardrone_at_set_progress_cmd: flag bit 0 = progressive; 0 = hover (hold position).
        for (r, p, g, y) in [
            (0.0, 0.0, 0.0, 0.0),
            (-0.0, 0.0, -0.0, 0.0),
            (f32::NAN, 0.0, 0.0, f32::NAN),
        ] {
            assert_eq!(
                AtCommand::pcmd(r, p, g, y).encode(7),
                "AT*PCMD=7,0,0,0,0,0\r"
            );
        }
        // Any non-zero value keeps the progressive flag (0.5 is 1056964608 as IEEE-754 bits).
        assert_eq!(
            AtCommand::pcmd(0.0, 0.0, 0.0, 0.5).encode(8),
            "AT*PCMD=8,1,0,0,0,1056964608\r"
        );
    }

    #[test]
    fn quote_aware_split() {
        let r = parse_command("AT*CONFIG=18,\"leds:leds_anim\",\"0,1073741824,3\"");
        assert_eq!(
            r,
            Ok((
                18,
                AtCommand::Config {
                    key: "leds:leds_anim".into(),
                    value: "0,1073741824,3".into()
                }
            ))
        );
        assert!(matches!(
            parse_command("AT*CONFIG=1,\"a,b"),
            Err(AtError::UnterminatedString(_))
        ));
    }

    #[test]
    fn packing_stays_under_1024() {
        let mut seq = AtSequencer::new();
        let long = "x".repeat(300);
        let cmds: Vec<AtCommand> = (0..10)
            .map(|_| AtCommand::Config {
                key: "custom:k".into(),
                value: long.clone(),
            })
            .collect();
        let grams = seq.pack(&cmds);
        assert!(grams.len() >= 3);
        let mut n = 0;
        let mut last = 0;
        for g in &grams {
            assert!(g.len() <= MAX_DATAGRAM);
            for r in parse_datagram(g) {
                let (s, _) = r.unwrap();
                assert_eq!(s, last + 1);
                last = s;
                n += 1;
            }
        }
        assert_eq!(n, 10);
        assert_eq!(seq.next_seq(), 11);
    }
}
