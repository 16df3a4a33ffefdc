//! The `tcp` carrier and port commands (`doc/yarp_protocol.dox`, "The connection protocol"
//! and "Port commands"; `AbstractCarrier.cpp`, `TcpCarrier.cpp`, `PortCommand.cpp`,
//! `Protocol.cpp` of YARP 3.5).
//!
//! A connection starts with an 8-byte protocol specifier, `Y A 0x64 0x1E 0 0 R P` for tcp
//! without acknowledgements or `Y A 0xE4 0x1E 0 0 R P` with them (7777 + 3, plus 128 for
//! acks, little-endian between `YA` and `RP`); then the sender's port name as a 4-byte
//! length (counting a NUL) and the name with its NUL. The receiver answers with 8 bytes,
//! `Y A p0 p1 0 0 R P` (its socket port, unused). Every message then carries an index,
//! `Y A 10 0 0 0 R P`, ten bytes `n 1 0xFF × 8` (n blocks, one reply block), the n block
//! lengths and a 0 (reply length), then the blocks. The first block is the port command:
//! `len ~ c 0 1` (8 bytes), where `c` is `d` (data, a reply expected), `D` (data, no
//! reply) or 0, in which case a NUL-terminated string of `len` bytes follows: `d <stamp>`
//! for data with an envelope (the [`Envelope`]), or a port command such as `/name` (connect
//! this output to the input port `/name`) or `q` (close). On a connection with acks the
//! receiver sends `Y A 0 0 0 0 R P` after each message. A reply (to `d`) is the reply's
//! bytes alone, with no index, before that acknowledgement.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use crate::bottle::{self, BottleError, Value};

/// The tcp carrier, without acknowledgements.
pub const TCP: [u8; 8] = *b"YA\x64\x1e\0\0RP";
/// The tcp carrier, with acknowledgements.
pub const TCP_ACK: [u8; 8] = *b"YA\xe4\x1e\0\0RP";
/// The longest message accepted from a peer.
pub const MAX_MESSAGE: usize = 1 << 24;

/// What can go wrong on a connection.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The socket failed or timed out.
    #[error("connection: {0}")]
    Io(#[from] io::Error),
    /// The peer sent bytes that break the protocol.
    #[error("protocol: {0}")]
    Protocol(String),
    /// A payload that is not a Bottle.
    #[error(transparent)]
    Bottle(#[from] BottleError),
}

/// `Y A <n> R P`: YARP's 8-byte framed number.
pub fn yarp_number(n: i32) -> [u8; 8] {
    let b = n.to_le_bytes();
    [b'Y', b'A', b[0], b[1], b[2], b[3], b'R', b'P']
}

/// The number in `Y A <n> R P`, or `None` if the frame is not one.
pub fn parse_yarp_number(b: &[u8; 8]) -> Option<i32> {
    (b[0] == b'Y' && b[1] == b'A' && b[6] == b'R' && b[7] == b'P')
        .then(|| i32::from_le_bytes([b[2], b[3], b[4], b[5]]))
}

/// A message's envelope: the sender's `yarp::os::Stamp` in text form, `<count> <time>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The stamp's sequence number.
    pub count: i64,
    /// The stamp's time \[s\], on the sender's clock (`yarp::os::Time::now()`, Unix time
    /// unless a network clock is in use).
    pub time_s: f64,
}

impl Envelope {
    /// Parses `"<count> <time>"`.
    pub fn parse(s: &str) -> Option<Self> {
        let mut it = s.split_whitespace();
        let count = it.next()?.parse().ok()?;
        let time_s: f64 = it.next()?.parse().ok()?;
        time_s.is_finite().then_some(Self { count, time_s })
    }

    /// The text form YARP writes.
    pub fn text(&self) -> String {
        format!("{} {:.6}", self.count, self.time_s)
    }
}

/// The port command that opens a message.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Data; `reply` if the sender waits for one.
    Data {
        /// Whether a reply is expected (`d`, not `D`).
        reply: bool,
        /// The envelope, if one was sent.
        envelope: Option<Envelope>,
    },
    /// A port command given as text (`/name`, `!name`, `~name`, `*`, `q`, `a`…).
    Text(String),
    /// A one-letter command other than data.
    Letter(u8),
}

impl Command {
    /// The command's bytes: the 8-byte header, and the string if it has one.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let (ch, text) = match self {
            Command::Data {
                reply,
                envelope: None,
            } => (if *reply { b'd' } else { b'D' }, None),
            Command::Data {
                reply,
                envelope: Some(e),
            } => (
                0,
                Some(format!("{} {}", if *reply { 'd' } else { 'D' }, e.text())),
            ),
            Command::Text(s) => (0, Some(s.clone())),
            Command::Letter(c) => (*c, None),
        };
        let len = text.as_ref().map_or(0, |t| t.len() as i32 + 1);
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&[b'~', ch, 0, 1]);
        if let Some(t) = text {
            out.extend_from_slice(t.as_bytes());
            out.push(0);
        }
    }

    /// Reads a command from the start of `bytes`, returning it and the bytes after it.
    pub fn decode(bytes: &[u8]) -> Result<(Command, &[u8]), WireError> {
        let bad = |m: &str| WireError::Protocol(m.to_owned());
        if bytes.len() < 8 || bytes[4] != b'~' {
            return Err(bad("a message without the 8-byte port command header"));
        }
        let ch = bytes[5];
        let rest = &bytes[8..];
        if ch != 0 {
            let cmd = match ch {
                b'd' | b'D' => Command::Data {
                    reply: ch == b'd',
                    envelope: None,
                },
                c => Command::Letter(c),
            };
            return Ok((cmd, rest));
        }
        let end = rest
            .iter()
            .position(|&c| c == 0)
            .ok_or_else(|| bad("an unterminated port command"))?;
        let text = String::from_utf8_lossy(&rest[..end]).into_owned();
        let rest = &rest[end + 1..];
        let cmd = match text.as_bytes().first() {
            Some(c @ (b'd' | b'D')) if text.len() == 1 || text.as_bytes()[1] == b' ' => Command::Data {
                reply: *c == b'd',
                envelope: text.get(2..).and_then(Envelope::parse),
            },
            _ => Command::Text(text),
        };
        Ok((cmd, rest))
    }
}

/// The index and blocks of one message, as the sender writes them.
pub fn encode_message(blocks: &[&[u8]], out: &mut Vec<u8>) {
    out.extend_from_slice(&yarp_number(10));
    out.push(blocks.len() as u8);
    out.push(1);
    out.extend_from_slice(&[0xff; 8]);
    for b in blocks {
        out.extend_from_slice(&(b.len() as i32).to_le_bytes());
    }
    out.extend_from_slice(&0i32.to_le_bytes());
    for b in blocks {
        out.extend_from_slice(b);
    }
}

/// Reads one message's index and returns its bytes (all blocks, concatenated).
pub fn read_message(r: &mut impl Read) -> Result<Vec<u8>, WireError> {
    let mut h = [0u8; 8];
    r.read_exact(&mut h)?;
    if parse_yarp_number(&h) != Some(10) {
        return Err(WireError::Protocol(format!(
            "an index header {h:02x?}, not YA 10 RP"
        )));
    }
    let mut idx = [0u8; 10];
    r.read_exact(&mut idx)?;
    let blocks = usize::from(idx[0]) + usize::from(idx[1]);
    let mut total = 0usize;
    for _ in 0..blocks {
        let mut n = [0u8; 4];
        r.read_exact(&mut n)?;
        let n = i32::from_le_bytes(n);
        total += usize::try_from(n).map_err(|_| WireError::Protocol(format!("a block length {n}")))?;
    }
    if total > MAX_MESSAGE {
        return Err(WireError::Protocol(format!("a message of {total} bytes")));
    }
    let mut body = vec![0u8; total];
    r.read_exact(&mut body)?;
    Ok(body)
}

/// The sending end of a tcp-carrier connection to a port.
pub struct Link {
    stream: TcpStream,
    ack: bool,
    buf: Vec<u8>,
}

impl Link {
    /// Connects to the port at `addr` as the port (or `external` name) `from`; `ack` picks
    /// the carrier variant with acknowledgements (needed for replies).
    pub fn connect(addr: SocketAddr, from: &str, ack: bool, timeout: Duration) -> Result<Self, WireError> {
        let stream = TcpStream::connect_timeout(&addr, timeout)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(timeout))?;
        stream.set_write_timeout(Some(timeout))?;
        let mut hello = Vec::with_capacity(16 + from.len());
        hello.extend_from_slice(if ack { &TCP_ACK } else { &TCP });
        hello.extend_from_slice(&(from.len() as i32 + 1).to_le_bytes());
        hello.extend_from_slice(from.as_bytes());
        hello.push(0);
        let mut link = Self {
            stream,
            ack,
            buf: Vec::with_capacity(1024),
        };
        link.stream.write_all(&hello)?;
        let mut reply = [0u8; 8];
        link.stream.read_exact(&mut reply)?;
        if parse_yarp_number(&reply).is_none() {
            return Err(WireError::Protocol(format!("a header reply {reply:02x?}")));
        }
        Ok(link)
    }

    /// Sends one message: `cmd` and then `payload` as its blocks.
    pub fn send(&mut self, cmd: &Command, payload: &[&[u8]]) -> Result<(), WireError> {
        let mut head = Vec::with_capacity(32);
        cmd.encode_into(&mut head);
        let mut blocks: Vec<&[u8]> = Vec::with_capacity(1 + payload.len());
        blocks.push(&head);
        blocks.extend_from_slice(payload);
        self.buf.clear();
        encode_message(&blocks, &mut self.buf);
        self.stream.write_all(&self.buf)?;
        Ok(())
    }

    /// Sends a Bottle as data without a reply, with `envelope` if given.
    pub fn post(&mut self, bottle: &[u8], envelope: Option<Envelope>) -> Result<(), WireError> {
        self.send(
            &Command::Data {
                reply: false,
                envelope,
            },
            &[bottle],
        )?;
        if self.ack {
            self.expect_ack()?;
        }
        Ok(())
    }

    /// Sends a Bottle and waits for the reply Bottle (an RPC). Needs a link with acks.
    pub fn call(&mut self, request: &[Value]) -> Result<Vec<Value>, WireError> {
        let body = Value::encode(request);
        self.send(
            &Command::Data {
                reply: true,
                envelope: None,
            },
            &[&body],
        )?;
        let reply = bottle::read_from(&mut self.stream)?;
        if self.ack {
            self.expect_ack()?;
        }
        Ok(reply)
    }

    fn expect_ack(&mut self) -> Result<(), WireError> {
        let mut h = [0u8; 8];
        self.stream.read_exact(&mut h)?;
        let n = parse_yarp_number(&h)
            .ok_or_else(|| WireError::Protocol(format!("an acknowledgement {h:02x?}")))?;
        let n = usize::try_from(n)
            .map_err(|_| WireError::Protocol(format!("an acknowledgement of length {n}")))?;
        io::copy(&mut (&mut self.stream).take(n as u64), &mut io::sink())?;
        Ok(())
    }

    /// Asks the output port at the other end to connect to the input port `input`
    /// (the `/name` port command), as `yarp connect` has the output do.
    pub fn request_connection(&mut self, input: &str) -> Result<(), WireError> {
        self.send(&Command::Text(input.to_owned()), &[])?;
        if self.ack {
            self.expect_ack()?;
        }
        Ok(())
    }

    /// The socket, e.g. to shut it down from another thread.
    pub fn stream(&self) -> &TcpStream {
        &self.stream
    }
}

/// The receiving end's handshake: reads the carrier and the sender's name, answers with
/// the header reply. Returns the sender's name and whether the connection uses acks.
pub fn accept_handshake(stream: &mut TcpStream) -> Result<(String, bool), WireError> {
    let mut h = [0u8; 8];
    stream.read_exact(&mut h)?;
    let ack = match h {
        TCP => false,
        TCP_ACK => true,
        other => {
            return Err(WireError::Protocol(format!(
                "carrier {:?} ({other:02x?}); this port speaks the tcp carrier only",
                String::from_utf8_lossy(&other)
            )));
        }
    };
    let mut n = [0u8; 4];
    stream.read_exact(&mut n)?;
    let n = i32::from_le_bytes(n);
    let n = usize::try_from(n)
        .ok()
        .filter(|&n| n <= 4096)
        .ok_or_else(|| WireError::Protocol(format!("a sender name of {n} bytes")))?;
    let mut name = vec![0u8; n];
    stream.read_exact(&mut name)?;
    if name.last() == Some(&0) {
        name.pop();
    }
    let port = stream.local_addr().map(|a| a.port()).unwrap_or(0);
    stream.write_all(&yarp_number(i32::from(port)))?;
    Ok((String::from_utf8_lossy(&name).into_owned(), ack))
}

/// Sends the acknowledgement a connection with acks expects after each message.
pub fn send_ack(stream: &mut TcpStream) -> io::Result<()> {
    stream.write_all(&yarp_number(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tcp_specifiers_are_the_documented_bytes() {
        assert_eq!(TCP, [b'Y', b'A', 0x64, 0x1e, 0, 0, b'R', b'P']);
        assert_eq!(TCP_ACK, [b'Y', b'A', 0xe4, 0x1e, 0, 0, b'R', b'P']);
        assert_eq!(parse_yarp_number(&TCP), Some(7777 + 3));
        assert_eq!(parse_yarp_number(&TCP_ACK), Some(7777 + 3 + 128));
    }

    #[test]
    fn port_commands_round_trip() {
        for cmd in [
            Command::Data {
                reply: true,
                envelope: None,
            },
            Command::Data {
                reply: false,
                envelope: None,
            },
            Command::Data {
                reply: false,
                envelope: Some(Envelope {
                    count: 42,
                    time_s: 1_766_000_000.25,
                }),
            },
            Command::Text("/catchds/yarp/state:i".into()),
            Command::Letter(b'q'),
        ] {
            let mut b = Vec::new();
            cmd.encode_into(&mut b);
            b.extend_from_slice(b"tail");
            let (back, rest) = Command::decode(&b).expect("decodes");
            assert_eq!(back, cmd);
            assert_eq!(rest, b"tail");
        }
        let mut b = Vec::new();
        Command::Data {
            reply: true,
            envelope: None,
        }
        .encode_into(&mut b);
        assert_eq!(b, [0, 0, 0, 0, b'~', b'd', 0, 1]);
    }

    #[test]
    fn a_message_is_its_index_then_its_blocks() {
        let mut m = Vec::new();
        encode_message(&[b"abc", b"de"], &mut m);
        assert_eq!(&m[..8], &yarp_number(10));
        assert_eq!(&m[8..18], &[2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        assert_eq!(read_message(&mut &m[..]).expect("reads"), b"abcde");
        let mut huge = m.clone();
        huge[18..22].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(read_message(&mut &huge[..]).is_err());
    }
}
