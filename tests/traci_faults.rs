//! Faults real SUMO cannot produce on demand, injected by a fake TraCI server on loopback:
//! a reply cut mid-message, garbage bytes, an absurd length, a server that never answers, and
//! an old API version. (The fake exists only to inject these faults; everything else is tested
//! against real SUMO.)

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use sumo_llm_rl::traci::codec::{Command, Status, Writer};
use sumo_llm_rl::traci::constants as tc;
use sumo_llm_rl::traci::{Client, TraciError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

fn version_reply(api: i32) -> Vec<u8> {
    let mut body = Vec::new();
    Status {
        command: tc::CMD_GETVERSION,
        result: 0,
        description: String::new(),
    }
    .encode()
    .encode_into(&mut body);
    let mut w = Writer::new();
    w.i32(api).string("SUMO fake");
    Command::new(tc::CMD_GETVERSION, w.buf).encode_into(&mut body);
    framed(&body)
}

fn framed(body: &[u8]) -> Vec<u8> {
    let mut out = ((body.len() + 4) as i32).to_be_bytes().to_vec();
    out.extend_from_slice(body);
    out
}

/// Serves the handshake, then answers the next request with `second` (None: never answers).
async fn fake(api: i32, second: Option<Vec<u8>>) -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = l.local_addr().unwrap();
    tokio::spawn(async move {
        let (mut s, _) = l.accept().await.unwrap();
        let mut buf = [0u8; 1024];
        let _ = s.read(&mut buf).await;
        s.write_all(&version_reply(api)).await.unwrap();
        let _ = s.read(&mut buf).await;
        match second {
            Some(bytes) => {
                let _ = s.write_all(&bytes).await;
                let _ = s.shutdown().await;
            }
            None => tokio::time::sleep(Duration::from_secs(3600)).await,
        }
    });
    addr
}

async fn client(addr: SocketAddr, io: Duration) -> Result<Client, TraciError> {
    Client::connect(addr, Duration::from_secs(5), io).await
}

#[tokio::test]
async fn old_api_versions_are_refused_newer_accepted() {
    let e = client(fake(19, None).await, Duration::from_secs(5))
        .await
        .unwrap_err();
    assert!(
        matches!(e, TraciError::UnsupportedVersion { api: 19, .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("1.28.0"), "{e}");
    let c = client(fake(25, None).await, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(c.version().api, 25);
}

#[tokio::test]
async fn a_reply_cut_mid_message_is_an_error() {
    let mut whole = Vec::new();
    Status {
        command: tc::CMD_SIMSTEP,
        result: 0,
        description: String::new(),
    }
    .encode()
    .encode_into(&mut whole);
    whole.extend(0i32.to_be_bytes());
    let mut cut = framed(&whole);
    cut.truncate(cut.len() - 3);
    let mut c = client(fake(22, Some(cut)).await, Duration::from_secs(5))
        .await
        .unwrap();
    let e = c.simulation_step(0.0).await.unwrap_err();
    assert!(matches!(e, TraciError::Closed), "{e:?}");
}

#[tokio::test]
async fn garbage_is_a_decode_error() {
    let garbage = framed(&[0x07, 0xff, 0x00, 0x10, 0x42, 0x42]);
    let mut c = client(fake(22, Some(garbage)).await, Duration::from_secs(5))
        .await
        .unwrap();
    let e = c.simulation_step(0.0).await.unwrap_err();
    assert!(
        matches!(e, TraciError::Decode(_) | TraciError::Protocol(_)),
        "{e:?}"
    );
}

#[tokio::test]
async fn an_absurd_length_is_refused_without_allocating() {
    let mut c = client(
        fake(22, Some(i32::MAX.to_be_bytes().to_vec())).await,
        Duration::from_secs(5),
    )
    .await
    .unwrap();
    let e = c.simulation_step(0.0).await.unwrap_err();
    assert!(matches!(e, TraciError::TooLarge { .. }), "{e:?}");
}

#[tokio::test]
async fn a_server_that_hangs_times_out() {
    let mut c = client(fake(22, None).await, Duration::from_millis(300))
        .await
        .unwrap();
    let t = Instant::now();
    let e = c.simulation_step(0.0).await.unwrap_err();
    assert!(matches!(e, TraciError::Timeout { .. }), "{e:?}");
    assert!(t.elapsed() < Duration::from_secs(5));
}
