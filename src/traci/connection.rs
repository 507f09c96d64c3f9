//! One TCP connection to SUMO: writes framed messages and reads framed replies, with a
//! deadline on every read so a hung SUMO gives an error instead of a hang.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::codec::{decode_message_length, encode_message, Command};
use super::error::{Result, TraciError};

/// Replies larger than this are refused rather than allocated (a context subscription over a
/// dense network is a few hundred kilobytes).
pub const MAX_REPLY_BYTES: usize = 256 << 20;

#[derive(Debug)]
pub struct Connection {
    stream: TcpStream,
    wbuf: Vec<u8>,
    rbuf: Vec<u8>,
    io_timeout: Duration,
}

impl Connection {
    /// Connects once; the caller (the launcher) owns the retry policy.
    pub async fn connect(
        addr: SocketAddr,
        timeout: Duration,
        io_timeout: Duration,
    ) -> Result<Self> {
        let stream = tokio::time::timeout(timeout, TcpStream::connect(addr))
            .await
            .map_err(|_| TraciError::Timeout {
                context: "connecting",
                after: timeout,
            })?
            .map_err(|error| TraciError::Io {
                context: "connecting",
                error,
            })?;
        // Every step is a small request/response; Nagle would add up to 40 ms per round trip.
        stream.set_nodelay(true).map_err(|error| TraciError::Io {
            context: "setting TCP_NODELAY",
            error,
        })?;
        Ok(Connection {
            stream,
            wbuf: Vec::with_capacity(1024),
            rbuf: Vec::with_capacity(64 * 1024),
            io_timeout,
        })
    }

    pub fn set_io_timeout(&mut self, t: Duration) {
        self.io_timeout = t;
    }

    /// Our end and SUMO's end of the socket.
    pub fn addrs(&self) -> std::io::Result<(SocketAddr, SocketAddr)> {
        Ok((self.stream.local_addr()?, self.stream.peer_addr()?))
    }

    pub fn io_timeout(&self) -> Duration {
        self.io_timeout
    }

    /// Sends `commands` in one message and returns the reply's body (without its length).
    pub async fn roundtrip<'a, I>(&mut self, commands: I) -> Result<&[u8]>
    where
        I: IntoIterator<Item = &'a Command>,
    {
        self.wbuf.clear();
        encode_message(commands, &mut self.wbuf);
        let t = self.io_timeout;
        tokio::time::timeout(t, self.stream.write_all(&self.wbuf))
            .await
            .map_err(|_| TraciError::Timeout {
                context: "sending a command",
                after: t,
            })?
            .map_err(|source| io_or_closed("sending a command", source))?;
        let mut header = [0u8; 4];
        read_exact_timeout(&mut self.stream, &mut header, t, "reading a reply header").await?;
        let n = decode_message_length(header)?;
        if n > MAX_REPLY_BYTES {
            return Err(TraciError::TooLarge {
                len: n,
                max: MAX_REPLY_BYTES,
            });
        }
        self.rbuf.resize(n, 0);
        read_exact_timeout(&mut self.stream, &mut self.rbuf, t, "reading a reply").await?;
        Ok(&self.rbuf)
    }
}

async fn read_exact_timeout(
    stream: &mut TcpStream,
    buf: &mut [u8],
    t: Duration,
    context: &'static str,
) -> Result<()> {
    match tokio::time::timeout(t, stream.read_exact(buf)).await {
        Err(_) => Err(TraciError::Timeout { context, after: t }),
        Ok(Err(e)) => Err(io_or_closed(context, e)),
        Ok(Ok(_)) => Ok(()),
    }
}

fn io_or_closed(context: &'static str, e: std::io::Error) -> TraciError {
    use std::io::ErrorKind::{BrokenPipe, ConnectionAborted, ConnectionReset, UnexpectedEof};
    match e.kind() {
        UnexpectedEof | ConnectionReset | BrokenPipe | ConnectionAborted => TraciError::Closed,
        _ => TraciError::Io { context, error: e },
    }
}
