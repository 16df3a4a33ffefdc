#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The protocol code against bytes captured from a real YARP 3.5 (`yarp/golden/*.hex`,
//! written by `scripts/yarp_capture.py`; the format and the commands are in
//! `yarp/golden/README.md`): the requests this crate writes are the bytes YARP's own
//! client wrote, and what YARP's board, name server and ports sent decodes to the values
//! they meant.

use catchds_yarp::board::{self, PROTOCOL_VERSION};
use catchds_yarp::bottle::{self, Value, vocab};
use catchds_yarp::name::Contact;
use catchds_yarp::wire::{self, Command, Envelope};

/// One TCP connection of a capture: the client's bytes and the server's.
struct Conn {
    client: Vec<u8>,
    server: Vec<u8>,
}

fn capture(name: &str) -> Vec<Conn> {
    let path = format!("{}/golden/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut conns: Vec<Conn> = Vec::new();
    for line in text.lines() {
        if line.starts_with("# connection") {
            conns.push(Conn {
                client: Vec::new(),
                server: Vec::new(),
            });
            continue;
        }
        let (dir, hex) = match line.split_at_checked(1) {
            Some((">", rest)) => (true, rest),
            Some(("<", rest)) => (false, rest),
            _ => continue,
        };
        let bytes: Vec<u8> = hex
            .split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).unwrap())
            .collect();
        let c = conns.last_mut().expect("bytes before a connection line");
        if dir {
            c.client.extend(bytes)
        } else {
            c.server.extend(bytes)
        }
    }
    assert!(!conns.is_empty(), "{path} holds no connection");
    conns
}

/// Splits a sender's stream into its handshake name and its messages' bodies.
fn messages(stream: &[u8]) -> (String, Vec<Vec<u8>>) {
    assert!(
        stream[..8] == wire::TCP_ACK || stream[..8] == wire::TCP,
        "a tcp carrier header"
    );
    let n = i32::from_le_bytes(stream[8..12].try_into().unwrap()) as usize;
    let name = String::from_utf8(stream[12..12 + n - 1].to_vec()).unwrap();
    let mut rest = &stream[12 + n..];
    let mut out = Vec::new();
    while !rest.is_empty() {
        out.push(wire::read_message(&mut rest).expect("a message"));
    }
    (name, out)
}

fn rpc(file: &str) -> (Vec<u8>, Vec<Value>) {
    let c = &capture(file)[0];
    // The server: the header reply, then the reply Bottle, then the acknowledgement.
    let mut s = &c.server[8..];
    let reply = bottle::read_from(&mut s).expect("the reply is a Bottle");
    assert_eq!(
        &s[..8],
        &wire::yarp_number(0),
        "an acknowledgement follows the reply"
    );
    (c.client.clone(), reply)
}

#[test]
fn a_request_is_the_message_yarps_own_client_writes() {
    let c = &capture("rpc_get_axes_vocab.hex")[0];
    let (name, msgs) = messages(&c.client);
    assert_eq!(name, "anon_rpc");
    // The same request, written by this crate, is the captured message byte for byte.
    let mut head = Vec::new();
    Command::Data {
        reply: true,
        envelope: None,
    }
    .encode_into(&mut head);
    let body = Value::encode(&[Value::vocab("get"), Value::vocab("axes")]);
    let mut ours = Vec::new();
    wire::encode_message(&[&head, &body], &mut ours);
    let header_and_name = 8 + 4 + name.len() + 1;
    assert_eq!(
        &c.client[header_and_name..header_and_name + ours.len()],
        &ours[..]
    );
    // Then `yarp rpc` says goodbye with the `q` port command.
    assert_eq!(Command::decode(&msgs[1]).unwrap().0, Command::Text("q".into()));
}

#[test]
fn the_boards_replies_decode_to_what_it_meant() {
    let (_, axes) = rpc("rpc_get_axes_vocab.hex");
    assert_eq!(axes[0], Value::Vocab(board::IS));
    assert_eq!(axes[1], Value::vocab("axes"));
    assert_eq!(axes[2], Value::Int32(16));
    assert_eq!(axes.last(), Some(&Value::vocab("ok")));
    let (_, prot) = rpc("rpc_get_prot_vocab.hex");
    let nums: Vec<i64> = prot.iter().filter_map(Value::as_i64).collect();
    assert_eq!((nums[0], nums[1]), PROTOCOL_VERSION, "{}", bottle::Text(&prot));
    let (_, llim) = rpc("rpc_get_llim.hex");
    assert_eq!(
        llim,
        vec![Value::Vocab(board::FAIL)],
        "fakeMotionControl reports no limits"
    );
    let (_, cmds) = rpc("rpc_get_cmds.hex");
    let modes = cmds.iter().find_map(Value::as_list).unwrap();
    assert_eq!(modes.len(), 16);
    assert!(modes.iter().all(|m| *m == Value::Vocab(board::MODE_POSITION)));
}

#[test]
fn the_state_stream_is_an_enveloped_vector_of_16_encoders() {
    let c = &capture("state_stream.hex")[0];
    let (name, msgs) = messages(&c.client);
    assert_eq!(name, "/icub/right_arm/state:o");
    assert!(msgs.len() >= 3);
    let mut last = None;
    for m in &msgs {
        let (cmd, payload) = Command::decode(m).unwrap();
        let Command::Data {
            reply: false,
            envelope: Some(Envelope { count, time_s }),
        } = cmd
        else {
            panic!("not enveloped streaming data: {cmd:?}")
        };
        assert_eq!(time_s, 0.0, "fakeMotionControl leaves its stamp at 0");
        if let Some(prev) = last {
            assert_eq!(count, prev + 1, "consecutive envelopes");
        }
        last = Some(count);
        let q = board::decode_vector(payload).unwrap();
        assert_eq!(q.len(), 16);
        assert_eq!(q[0], 30.0, "joint 0 was moved to 30 degrees before the capture");
        // Re-encoded, the payload is the bytes YARP sent.
        let mut again = Vec::new();
        board::encode_vector(&q, &mut again);
        assert_eq!(again, payload);
    }
    // The reader acknowledged every message.
    let acks = &c.server[8..];
    assert_eq!(acks.len(), 8 * msgs.len());
    assert!(acks.chunks(8).all(|a| a == wire::yarp_number(0)));
}

#[test]
fn strings_and_nested_lists_are_written_as_yarp_3_writes_them() {
    let c = &capture("write_strings.hex")[0];
    let (_, msgs) = messages(&c.client);
    let (cmd, payload) = Command::decode(&msgs[0]).unwrap();
    assert_eq!(
        cmd,
        Command::Data {
            reply: false,
            envelope: None
        }
    );
    let want = vec![
        Value::str("hello"),
        Value::str("two words"),
        Value::Int32(3),
        Value::Float64(4.5),
        Value::Vocab(vocab("set")),
        Value::List(vec![Value::Int32(1), Value::Int32(2)]),
    ];
    assert_eq!(bottle::decode(payload).unwrap(), want);
    assert_eq!(
        Value::encode(&want),
        payload,
        "no NUL after strings, lists tagged in place"
    );
}

#[test]
fn a_position_direct_stream_is_the_standard_clients_command_message() {
    let c = &capture("command_stream.hex")[0];
    let (_, msgs) = messages(&c.client);
    let group = msgs
        .iter()
        .map(|m| Command::decode(m).unwrap().1.to_vec())
        .find(|p| {
            bottle::decode(p)
                .is_ok_and(|items| items[0].as_list().is_some_and(|h| h[0] == Value::vocab("dpog")))
        })
        .expect("a [dpog] message");
    let items = bottle::decode(&group).unwrap();
    let joints: Vec<Value> = (0..16).map(Value::Int32).collect();
    assert_eq!(
        items[0],
        Value::List(vec![
            Value::vocab("dpog"),
            Value::Int32(16),
            Value::List(joints.clone())
        ])
    );
    let refs: Vec<f64> = items[1]
        .as_list()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(refs[0], 25.0);
    // This crate writes the same bytes for the same command.
    let head = Value::encode(&[Value::vocab("dpog"), Value::Int32(16), Value::List(joints)]);
    let mut ours = Vec::new();
    board::encode_command_message(&head, &refs, &mut ours);
    assert_eq!(ours, group);
}

#[test]
fn the_name_servers_answers_are_contacts() {
    let c = &capture("name_query.hex")[0];
    let req = String::from_utf8(c.client.clone()).unwrap();
    assert!(req.starts_with("NAME_SERVER query /foo"), "{req:?}");
    let reply = String::from_utf8(c.server.clone()).unwrap();
    let contact = reply
        .lines()
        .find_map(Contact::parse)
        .expect("a registration line");
    assert_eq!(contact.name, "/foo");
    assert_eq!(contact.addr.port(), 10123);
    assert!(reply.trim_end().ends_with("*** end of message"));
}
