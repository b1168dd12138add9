//! The drone's anonymous FTP server, reduced to what the SDK and ardrone_autonomy need: they read
//! `version.txt` over a passive connection before anything else.

use std::io::{BufRead, BufReader, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::config::FIRMWARE_VERSION;

/// The content of `version.txt`.
pub fn version_txt() -> String {
    format!("{FIRMWARE_VERSION}\n")
}

/// Accepts FTP control connections on `listener` until `stop`; one thread per connection.
pub fn serve(listener: TcpListener, stop: Arc<AtomicBool>) {
    let _ = listener.set_nonblocking(true);
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let _ = session(stream, &stop);
                });
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// The `227` reply for a passive socket at `addr`.
fn pasv_reply(addr: SocketAddr) -> String {
    let ip = match addr.ip() {
        IpAddr::V4(v4) => v4.octets(),
        IpAddr::V6(_) => [127, 0, 0, 1],
    };
    let p = addr.port();
    format!(
        "227 Entering Passive Mode ({},{},{},{},{},{})\n",
        ip[0],
        ip[1],
        ip[2],
        ip[3],
        p >> 8,
        p & 0xFF
    )
}

/// One control connection: greeting, then one reply per command line.
fn session(stream: TcpStream, stop: &AtomicBool) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_millis(200)))?;
    stream.set_write_timeout(Some(Duration::from_secs(2)))?;
    let local = stream.local_addr()?;
    let mut out = stream.try_clone()?;
    let mut reader = BufReader::new(stream);
    out.write_all(b"220 Operation successful\n")?;
    let mut passive: Option<TcpListener> = None;
    let mut line = String::new();
    let mut idle = 0u32;
    while !stop.load(Ordering::Relaxed) {
        line.clear();
        match reader.read_line(&mut line) {
            Ok(0) => return Ok(()),
            Ok(_) => idle = 0,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                idle += 1;
                if idle > 300 {
                    return Ok(());
                }
                continue;
            }
            Err(e) => return Err(e),
        }
        let cmd = line.trim_end_matches(['\r', '\n']);
        let (verb, arg) = cmd.split_once(' ').unwrap_or((cmd, ""));
        let file = version_txt();
        match verb.to_ascii_uppercase().as_str() {
            "USER" => out.write_all(b"230 Operation successful\n")?,
            "PASS" => out.write_all(b"230 Operation successful\n")?,
            "TYPE" => out.write_all(b"200 Operation successful\n")?,
            "SYST" => out.write_all(b"215 UNIX Type: L8\n")?,
            "PWD" => out.write_all(b"257 \"/\"\n")?,
            "NOOP" => out.write_all(b"200 Operation successful\n")?,
            "PASV" => {
                let l = TcpListener::bind(SocketAddr::new(local.ip(), 0))?;
                out.write_all(pasv_reply(l.local_addr()?).as_bytes())?;
                passive = Some(l);
            }
            "SIZE" if arg.trim_start_matches('/') == "version.txt" => {
                out.write_all(format!("213 {}\n", file.len()).as_bytes())?
            }
            "RETR" if arg.trim_start_matches('/') == "version.txt" => match passive.take() {
                Some(l) => {
                    out.write_all(b"150 Opening BINARY connection\n")?;
                    let (mut data, _) = l.accept()?;
                    data.write_all(file.as_bytes())?;
                    drop(data);
                    out.write_all(b"226 Operation successful\n")?;
                }
                None => out.write_all(b"425 Use PASV first\n")?,
            },
            "SIZE" | "RETR" => out.write_all(b"550 No such file\n")?,
            "QUIT" => {
                out.write_all(b"221 Goodbye\n")?;
                return Ok(());
            }
            _ => out.write_all(b"502 Command not implemented\n")?,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pasv_reply_encodes_port() {
        let a: SocketAddr = "127.0.0.1:5000"
            .parse()
            .unwrap_or_else(|_| SocketAddr::from(([127, 0, 0, 1], 0)));
        assert_eq!(
            pasv_reply(a),
            "227 Entering Passive Mode (127,0,0,1,19,136)\n"
        );
    }
}
