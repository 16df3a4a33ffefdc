//! The name server: where ports are (`doc/name_server.dox`, `NameClient.cpp` of YARP 3.5).
//!
//! YARP's own client sends queries as text on a raw TCP connection, `NAME_SERVER query
//! /port\n`; the first eight bytes (`NAME_SER`) select the server's name-server carrier, and
//! the answer is lines ending with one that starts `*` (`*** end of message`) or `[`:
//! `registration name /port ip 127.0.0.1 port 10002 type tcp`. Registration and removal
//! take the same form (`register /port tcp IP PORT`, `unregister /port`). Where the
//! server is comes from `--yarp-name-server` or from YARP's config file, `yarp.conf` in
//! `$YARP_CONFIG_HOME`, `$XDG_CONFIG_HOME/yarp` or `~/.config/yarp` (`NameConfig.cpp`; the
//! default namespace `/root` only), whose first line is `IP PORT yarp`.

use std::io::{BufRead, BufReader, Write};
use std::net::{IpAddr, SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;

/// What can go wrong with the name server.
#[derive(Debug, thiserror::Error)]
pub enum NameError {
    /// No answer from the name server.
    #[error("name server {addr}: {source} (is yarpserver running there? see `--yarp-name-server`)")]
    Unreachable {
        /// Its address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// Its address cannot be found.
    #[error("no name server address: {0}")]
    Config(String),
    /// An answer that is not a registration.
    #[error("the name server answered {0:?}")]
    Refused(String),
}

/// Where a port listens, as the name server has it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contact {
    /// The port's name, e.g. `/icub/right_arm/rpc:i`.
    pub name: String,
    /// Its address.
    pub addr: SocketAddr,
    /// The carrier it registered with (`tcp` for ports).
    pub carrier: String,
}

impl Contact {
    /// Parses `registration name /port ip IP port N type CARRIER`.
    pub fn parse(line: &str) -> Option<Self> {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() < 9 || w[0] != "registration" || w[1] != "name" || w[3] != "ip" || w[5] != "port" {
            return None;
        }
        let ip: IpAddr = w[4].parse().ok()?;
        let port: u16 = w[6].parse().ok()?;
        (port != 0).then(|| Contact {
            name: w[2].to_owned(),
            addr: SocketAddr::new(ip, port),
            carrier: w[8].to_owned(),
        })
    }
}

/// A client of one name server.
#[derive(Debug, Clone)]
pub struct NameServer {
    addr: SocketAddr,
    timeout: Duration,
}

impl NameServer {
    /// The name server at `addr`.
    pub fn new(addr: SocketAddr) -> Self {
        Self {
            addr,
            timeout: Duration::from_secs(2),
        }
    }

    /// The name server at `host:port`, or where YARP's config file says if `None`.
    pub fn locate(spec: Option<&str>) -> Result<Self, NameError> {
        if let Some(s) = spec {
            let addr = s
                .to_socket_addrs()
                .map_err(|e| NameError::Config(format!("{s:?}: {e} (expected HOST:PORT)")))?
                .next()
                .ok_or_else(|| NameError::Config(format!("{s:?} resolves to nothing")))?;
            return Ok(Self::new(addr));
        }
        let dirs: Vec<PathBuf> = std::env::var_os("YARP_CONFIG_HOME")
            .map(PathBuf::from)
            .into_iter()
            .chain(std::env::var_os("XDG_CONFIG_HOME").map(|d| PathBuf::from(d).join("yarp")))
            .chain(std::env::var_os("HOME").map(|d| PathBuf::from(d).join(".config/yarp")))
            .collect();
        for d in &dirs {
            let file = d.join("yarp.conf");
            if let Ok(text) = std::fs::read_to_string(&file) {
                let mut w = text.split_whitespace();
                if let (Some(ip), Some(port)) = (w.next(), w.next()) {
                    return Self::locate(Some(&format!("{ip}:{port}")));
                }
                return Err(NameError::Config(format!(
                    "{} is not `IP PORT yarp`",
                    file.display()
                )));
            }
        }
        Err(NameError::Config(format!(
            "no yarp.conf in {dirs:?}; give --yarp-name-server HOST:PORT (yarpserver's default port is 10000)"
        )))
    }

    /// Its address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The local address this machine reaches the name server from: the one to register
    /// ports on, so the robot's machines can reach them.
    pub fn local_ip(&self) -> Result<IpAddr, NameError> {
        let s = TcpStream::connect_timeout(&self.addr, self.timeout).map_err(|e| self.unreachable(e))?;
        s.local_addr().map(|a| a.ip()).map_err(|e| self.unreachable(e))
    }

    fn unreachable(&self, source: std::io::Error) -> NameError {
        NameError::Unreachable {
            addr: self.addr,
            source,
        }
    }

    /// Sends `NAME_SERVER <cmd>` and returns the answer's lines.
    pub fn request(&self, cmd: &str) -> Result<Vec<String>, NameError> {
        let mut s = TcpStream::connect_timeout(&self.addr, self.timeout).map_err(|e| self.unreachable(e))?;
        s.set_read_timeout(Some(self.timeout))
            .map_err(|e| self.unreachable(e))?;
        s.write_all(format!("NAME_SERVER {cmd}\n").as_bytes())
            .map_err(|e| self.unreachable(e))?;
        let mut lines = Vec::new();
        let mut r = BufReader::new(s);
        loop {
            let mut line = String::new();
            let n = r.read_line(&mut line).map_err(|e| self.unreachable(e))?;
            if n == 0 {
                break;
            }
            let line = line.trim_end().to_owned();
            let last = line.starts_with('*') || line.starts_with('[');
            lines.push(line);
            if last || lines.len() > 64 {
                break;
            }
        }
        Ok(lines)
    }

    /// Where `port` is, or `None` if it is not registered.
    pub fn query(&self, port: &str) -> Result<Option<Contact>, NameError> {
        Ok(self
            .request(&format!("query {port}"))?
            .iter()
            .find_map(|l| Contact::parse(l)))
    }

    /// Registers `port` as listening at `addr` with the tcp carrier.
    pub fn register(&self, port: &str, addr: SocketAddr) -> Result<Contact, NameError> {
        let lines = self.request(&format!("register {port} tcp {} {}", addr.ip(), addr.port()))?;
        lines
            .iter()
            .find_map(|l| Contact::parse(l))
            .filter(|c| c.addr == addr)
            .ok_or_else(|| NameError::Refused(lines.join(" | ")))
    }

    /// Removes `port`'s registration.
    pub fn unregister(&self, port: &str) -> Result<(), NameError> {
        self.request(&format!("unregister {port}")).map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_registration_line_is_a_contact() {
        let c = Contact::parse("registration name /icub/right_arm/rpc:i ip 127.0.0.1 port 10002 type tcp")
            .expect("parses");
        assert_eq!(c.name, "/icub/right_arm/rpc:i");
        assert_eq!(c.addr, "127.0.0.1:10002".parse().expect("addr"));
        assert_eq!(c.carrier, "tcp");
        assert_eq!(
            Contact::parse("registration name /x ip none port 0 type tcp"),
            None
        );
        assert_eq!(Contact::parse("*** end of message"), None);
    }
}
