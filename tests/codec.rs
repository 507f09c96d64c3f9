//! The TraCI wire codec without SUMO: round trips of every value type and header form, and
//! property tests feeding arbitrary and truncated bytes to the decoders.

use proptest::prelude::*;
use sumo_llm_rl::traci::codec::{
    decode_commands, decode_message, encode_message, read_status, Command, Reader, Status, Value,
    Writer,
};
use sumo_llm_rl::traci::constants as tc;
use sumo_llm_rl::traci::protocol::{self, parse_replies, read_subscription_response, Reply};

fn roundtrip(v: &Value) -> Value {
    let mut w = Writer::new();
    w.value(v);
    let mut r = Reader::new(&w.buf);
    let back = r.value().expect("decodes");
    assert!(r.is_empty(), "trailing bytes after {v:?}");
    back
}

#[test]
fn every_value_type_round_trips() {
    let values = vec![
        Value::UByte(255),
        Value::Byte(-7),
        Value::Int(-123_456),
        Value::Double(-0.125),
        Value::String("veh.0 ü".into()),
        Value::String(String::new()),
        Value::StringList(vec!["a".into(), String::new(), "ccc".into()]),
        Value::DoubleList(vec![1.0, -2.5, f64::MAX]),
        Value::Compound(vec![
            Value::Int(2),
            Value::String("x".into()),
            Value::Compound(vec![Value::Double(1.5)]),
        ]),
        Value::Position2D { x: 1.25, y: -3.0 },
        Value::Position3D {
            x: 1.0,
            y: 2.0,
            z: 3.0,
        },
        Value::LonLat {
            lon: 13.4,
            lat: 52.5,
        },
        Value::RoadMap {
            road: "e_main".into(),
            pos: 12.5,
            lane: 2,
        },
        Value::Polygon(vec![(0.0, 0.0), (1.0, 2.0)]),
        Value::Polygon((0..300).map(|i| (f64::from(i), 0.0)).collect()),
        Value::Color {
            r: 255,
            g: 0,
            b: 10,
            a: 200,
        },
    ];
    for v in &values {
        assert_eq!(&roundtrip(v), v);
    }
}

#[test]
fn typed_encodings_match_the_python_client_byte_for_byte() {
    // struct.pack("!Bi", TYPE_INTEGER, 5), ("!Bd", TYPE_DOUBLE, 1.0), ("!Bi", TYPE_STRING, 2)+b"ab"
    let mut w = Writer::new();
    w.value(&Value::Int(5))
        .value(&Value::Double(1.0))
        .value(&Value::String("ab".into()));
    assert_eq!(
        w.buf,
        [0x09, 0, 0, 0, 5, 0x0b, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0, 0x0c, 0, 0, 0, 2, b'a', b'b']
    );
}

#[test]
fn neighbour_lists_use_untyped_pairs() {
    let v = Value::IdDistList(vec![("a".into(), 1.5), ("bb".into(), -2.0)]);
    let mut w = Writer::new();
    w.value(&v);
    assert_eq!(w.buf[0], tc::TYPE_COMPOUND);
    let mut r = Reader::new(&w.buf);
    assert_eq!(
        r.var_value(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_NEIGHBORS)
            .unwrap(),
        v
    );
    assert!(r.is_empty());
}

#[test]
fn short_and_long_command_headers() {
    for len in [0usize, 1, 253, 254, 255, 1000, 70_000] {
        let c = Command::new(0xa4, vec![7; len]);
        let mut out = Vec::new();
        encode_message([&c], &mut out);
        // total length prefix
        assert_eq!(
            i32::from_be_bytes(out[..4].try_into().unwrap()) as usize,
            out.len()
        );
        if len + 2 <= 255 {
            assert_eq!(out[4] as usize, len + 2, "short header for {len}");
        } else {
            assert_eq!(out[4], 0, "long header for {len}");
            assert_eq!(
                i32::from_be_bytes(out[5..9].try_into().unwrap()) as usize,
                len + 6
            );
        }
        let cmds = decode_message(&out).unwrap();
        assert_eq!(cmds.len(), 1);
        assert_eq!(cmds[0].id, 0xa4);
        assert_eq!(cmds[0].body.len(), len);
    }
}

#[test]
fn several_commands_in_one_message() {
    let a = protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_SPEED, "v0", None);
    let b = protocol::simulation_step(12.5);
    let c = protocol::set(
        tc::CMD_SET_VEHICLE_VARIABLE,
        tc::VAR_SPEED,
        "v0",
        &Value::Double(3.0),
    );
    let mut out = Vec::new();
    encode_message([&a.command, &b.command, &c.command], &mut out);
    let cmds = decode_message(&out).unwrap();
    let ids: Vec<u8> = cmds.iter().map(|c| c.id).collect();
    assert_eq!(
        ids,
        [
            tc::CMD_GET_VEHICLE_VARIABLE,
            tc::CMD_SIMSTEP,
            tc::CMD_SET_VEHICLE_VARIABLE
        ]
    );
    assert_eq!(cmds[1].body, 12.5f64.to_be_bytes());
}

fn status(cmd: u8, result: u8, text: &str) -> Vec<u8> {
    let mut out = Vec::new();
    Status {
        command: cmd,
        result,
        description: text.into(),
    }
    .encode()
    .encode_into(&mut out);
    out
}

#[test]
fn status_round_trip_and_sumo_errors_reach_the_caller() {
    let bytes = status(0xc4, tc::RTYPE_ERR, "Vehicle 'x' is not known.");
    let st = read_status(&mut Reader::new(&bytes)).unwrap();
    assert_eq!(st.command, 0xc4);
    assert!(!st.is_ok());
    let req = protocol::set(
        tc::CMD_SET_VEHICLE_VARIABLE,
        tc::VAR_SPEED,
        "x",
        &Value::Double(1.0),
    );
    let err = parse_replies(&bytes, &[req]).unwrap_err().to_string();
    assert!(err.contains("Vehicle 'x' is not known."), "{err}");
}

fn response(id: u8, body: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    Command::new(id, body.to_vec()).encode_into(&mut out);
    out
}

#[test]
fn getter_reply_is_checked_and_decoded() {
    let req = protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_SPEED, "v0", None);
    let mut bytes = status(tc::CMD_GET_VEHICLE_VARIABLE, 0, "");
    let mut w = Writer::new();
    w.u8(tc::VAR_SPEED).string("v0").value(&Value::Double(27.5));
    bytes.extend(response(tc::CMD_GET_VEHICLE_VARIABLE + 0x10, &w.buf));
    let r = parse_replies(&bytes, std::slice::from_ref(&req)).unwrap();
    assert_eq!(r, vec![Reply::Value(Value::Double(27.5))]);

    // A reply for another object is a protocol violation, not a silent mix-up.
    let mut bad = status(tc::CMD_GET_VEHICLE_VARIABLE, 0, "");
    let mut w = Writer::new();
    w.u8(tc::VAR_SPEED).string("v1").value(&Value::Double(27.5));
    bad.extend(response(tc::CMD_GET_VEHICLE_VARIABLE + 0x10, &w.buf));
    assert!(parse_replies(&bad, &[req]).is_err());
}

#[test]
fn step_reply_with_variable_and_context_subscriptions() {
    let mut body = status(tc::CMD_SIMSTEP, 0, "");
    body.extend(2i32.to_be_bytes());
    // variable subscription response for "ego": 2 vars, one failing
    let mut w = Writer::new();
    w.string("ego").u8(2);
    w.u8(tc::VAR_SPEED).u8(0).value(&Value::Double(25.0));
    w.u8(tc::VAR_LANE_INDEX)
        .u8(tc::RTYPE_ERR)
        .value(&Value::String("no lane".into()));
    body.extend(response(0xe4, &w.buf));
    // context subscription response: domain vehicle, 1 var, 2 objects
    let mut w = Writer::new();
    w.string("ego")
        .u8(tc::CMD_GET_VEHICLE_VARIABLE)
        .u8(1)
        .i32(2);
    for (id, v) in [("a", 20.0), ("b", 22.0)] {
        w.string(id)
            .u8(tc::VAR_SPEED)
            .u8(0)
            .value(&Value::Double(v));
    }
    body.extend(response(0x94, &w.buf));
    let r = parse_replies(&body, &[protocol::simulation_step(0.0)]).unwrap();
    let Reply::Step(subs) = &r[0] else {
        panic!("{r:?}")
    };
    assert_eq!(subs.len(), 2);
    match &subs[0] {
        sumo_llm_rl::traci::SubscriptionResponse::Variable { object, vars, .. } => {
            assert_eq!(object, "ego");
            assert_eq!(vars[0].value, Ok(Value::Double(25.0)));
            assert_eq!(vars[1].value, Err("no lane".to_string()));
        }
        other => panic!("{other:?}"),
    }
    match &subs[1] {
        sumo_llm_rl::traci::SubscriptionResponse::Context {
            objects, domain, ..
        } => {
            assert_eq!(*domain, tc::CMD_GET_VEHICLE_VARIABLE);
            assert_eq!(objects.len(), 2);
            assert_eq!(objects[1].0, "b");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn hostile_counts_do_not_allocate() {
    // A string list claiming 2^31-1 entries in 9 bytes must fail fast.
    let mut w = Writer::new();
    w.u8(tc::TYPE_STRINGLIST).i32(i32::MAX).i32(1);
    assert!(Reader::new(&w.buf).value().is_err());
    let mut w = Writer::new();
    w.u8(tc::TYPE_COMPOUND).i32(i32::MAX);
    assert!(Reader::new(&w.buf).value().is_err());
    // Negative counts are invalid, not huge.
    let mut w = Writer::new();
    w.u8(tc::TYPE_STRING).i32(-1);
    assert!(Reader::new(&w.buf).value().is_err());
    // Deeply nested compounds are refused instead of overflowing the stack.
    let mut bytes = Vec::new();
    for _ in 0..10_000 {
        bytes.push(tc::TYPE_COMPOUND);
        bytes.extend(1i32.to_be_bytes());
    }
    assert!(Reader::new(&bytes).value().is_err());
}

fn arb_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        any::<u8>().prop_map(Value::UByte),
        any::<i8>().prop_map(Value::Byte),
        any::<i32>().prop_map(Value::Int),
        any::<f64>()
            .prop_filter("NaN != NaN", |f| !f.is_nan())
            .prop_map(Value::Double),
        ".{0,20}".prop_map(Value::String),
        prop::collection::vec(".{0,8}", 0..5).prop_map(Value::StringList),
        (any::<i32>(), any::<i32>()).prop_map(|(x, y)| Value::Position2D {
            x: f64::from(x),
            y: f64::from(y)
        }),
        (any::<u8>(), any::<u8>(), any::<u8>(), any::<u8>())
            .prop_map(|(r, g, b, a)| Value::Color { r, g, b, a }),
    ];
    leaf.prop_recursive(3, 24, 6, |inner| {
        prop::collection::vec(inner, 0..6).prop_map(Value::Compound)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_values_round_trip(v in arb_value()) {
        prop_assert_eq!(roundtrip(&v), v);
    }

    #[test]
    fn truncated_values_are_errors(v in arb_value(), cut in 0usize..1000) {
        let mut w = Writer::new();
        w.value(&v);
        let cut = cut % w.buf.len().max(1);
        if cut < w.buf.len() {
            prop_assert!(Reader::new(&w.buf[..cut]).value().is_err());
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = Reader::new(&bytes).value();
        let _ = decode_message(&bytes);
        let _ = decode_commands(&bytes);
        let _ = read_status(&mut Reader::new(&bytes));
        let _ = read_subscription_response(&mut Reader::new(&bytes));
        let _ = parse_replies(&bytes, &[protocol::simulation_step(0.0)]);
        let _ = parse_replies(&bytes, &[protocol::get_version()]);
        let _ = parse_replies(&bytes, &[protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_NEIGHBORS, "e", None)]);
    }

    #[test]
    fn messages_round_trip(payloads in prop::collection::vec((any::<u8>(), prop::collection::vec(any::<u8>(), 0..400)), 0..6)) {
        let cmds: Vec<Command> = payloads.into_iter().map(|(id, p)| Command::new(id, p)).collect();
        let mut out = Vec::new();
        encode_message(&cmds, &mut out);
        let back = decode_message(&out).unwrap();
        prop_assert_eq!(back.len(), cmds.len());
        for (b, c) in back.iter().zip(&cmds) {
            prop_assert_eq!(b.id, c.id);
            prop_assert_eq!(b.body, &c.payload[..]);
        }
        // Every strict prefix of a message is an error, never a panic.
        for cut in [0, out.len() / 2, out.len().saturating_sub(1)] {
            if cut < out.len() {
                prop_assert!(decode_message(&out[..cut]).is_err());
            }
        }
    }
}
