//! Who owns the SUMO end of a loopback TCP connection, read from Linux's `/proc`: the
//! launcher uses it to make sure its client talks to the SUMO it started, not to another
//! worker's SUMO that took the port first.
//!
//! A socket's owner is found by its inode: `/proc/net/tcp` (and `tcp6`) list every socket with
//! its addresses, state and inode, and `/proc/<pid>/fd` links to `socket:[inode]` for each
//! socket a process holds. Where `/proc` is missing or unreadable (not Linux), every answer is
//! [`Owner::Unknown`] and the launcher relies on the handshake alone.

use std::collections::HashSet;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::path::Path;

/// Whose socket it is, relative to the process tree of one child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner {
    /// The child (or one of its descendants) holds it.
    Ours,
    /// Some other process holds it.
    Other,
    /// No such socket (yet).
    Nobody,
    /// `/proc` cannot tell (not Linux, or unreadable).
    Unknown,
}

/// The kernel's TCP states as `/proc/net/tcp` prints them.
const ESTABLISHED: u8 = 0x01;
const LISTEN: u8 = 0x0A;

/// One line of `/proc/net/tcp{,6}`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct TcpEntry {
    local: SocketAddr,
    remote: SocketAddr,
    state: u8,
    inode: u64,
}

/// Who listens on TCP `port` (any address), relative to `pid`'s process tree.
pub fn listener_owner(pid: u32, port: u16) -> Owner {
    owner_of(pid, |e| e.state == LISTEN && e.local.port() == port)
}

/// Who holds the server end of the connection whose client end is `local` -> `peer`.
pub fn server_end_owner(pid: u32, local: SocketAddr, peer: SocketAddr) -> Owner {
    owner_of(pid, |e| {
        e.state == ESTABLISHED
            && same_endpoint(e.local, peer)
            && same_endpoint(e.remote, local)
            // A connection not yet accepted has no inode.
            && e.inode != 0
    })
}

fn owner_of(pid: u32, wanted: impl Fn(&TcpEntry) -> bool) -> Owner {
    let Some(entries) = tcp_entries() else {
        return Owner::Unknown;
    };
    let found: Vec<u64> = entries
        .iter()
        .filter(|e| wanted(e))
        .map(|e| e.inode)
        .collect();
    if found.is_empty() {
        return Owner::Nobody;
    }
    let Some(ours) = tree_socket_inodes(pid) else {
        return Owner::Unknown;
    };
    if found.iter().any(|i| ours.contains(i)) {
        Owner::Ours
    } else {
        Owner::Other
    }
}

fn same_endpoint(a: SocketAddr, b: SocketAddr) -> bool {
    a.port() == b.port() && a.ip().to_canonical() == b.ip().to_canonical()
}

/// Every TCP socket of this network namespace; `None` if `/proc/net/tcp` cannot be read.
fn tcp_entries() -> Option<Vec<TcpEntry>> {
    let v4 = std::fs::read_to_string("/proc/net/tcp").ok()?;
    // No tcp6 on a kernel without IPv6.
    let v6 = std::fs::read_to_string("/proc/net/tcp6").unwrap_or_default();
    Some(
        v4.lines()
            .chain(v6.lines())
            // The header lines parse as nothing.
            .filter_map(parse_tcp_line)
            .collect(),
    )
}

/// `  0: 0100007F:1F90 00000000:0000 0A ... uid timeout inode ...`
fn parse_tcp_line(line: &str) -> Option<TcpEntry> {
    let f: Vec<&str> = line.split_whitespace().collect();
    if f.len() < 10 {
        return None;
    }
    Some(TcpEntry {
        local: parse_endpoint(f[1])?,
        remote: parse_endpoint(f[2])?,
        state: u8::from_str_radix(f[3], 16).ok()?,
        inode: f[9].parse().ok()?,
    })
}

/// `ADDR:PORT` in hex; the address is printed as native-endian 32-bit words of the
/// network-order bytes, so each word's native bytes are the address bytes.
fn parse_endpoint(s: &str) -> Option<SocketAddr> {
    let (addr, port) = s.split_once(':')?;
    let port = u16::from_str_radix(port, 16).ok()?;
    let word = |i: usize| -> Option<[u8; 4]> {
        let w = u32::from_str_radix(addr.get(8 * i..8 * i + 8)?, 16).ok()?;
        Some(w.to_ne_bytes())
    };
    let ip = match addr.len() {
        8 => IpAddr::V4(Ipv4Addr::from(word(0)?)),
        32 => {
            let mut b = [0u8; 16];
            for i in 0..4 {
                b[4 * i..4 * i + 4].copy_from_slice(&word(i)?);
            }
            IpAddr::V6(Ipv6Addr::from(b))
        }
        _ => return None,
    };
    Some(SocketAddr::new(ip, port))
}

/// Socket inodes held by `pid` and its descendants (a `sumo` that is a wrapper starting the
/// real binary still counts as ours); `None` if `/proc/<pid>/fd` cannot be read.
fn tree_socket_inodes(pid: u32) -> Option<HashSet<u64>> {
    let mut inodes = socket_inodes(pid)?;
    let mut todo = children(pid);
    let mut seen = HashSet::new();
    while let Some(p) = todo.pop() {
        if seen.insert(p) {
            inodes.extend(socket_inodes(p).unwrap_or_default());
            todo.extend(children(p));
        }
    }
    Some(inodes)
}

fn socket_inodes(pid: u32) -> Option<HashSet<u64>> {
    let dir = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?;
    Some(
        dir.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
            .filter_map(|l| socket_inode(&l))
            .collect(),
    )
}

fn socket_inode(link: &Path) -> Option<u64> {
    link.to_str()?
        .strip_prefix("socket:[")?
        .strip_suffix(']')?
        .parse()
        .ok()
}

/// Children of every thread of `pid` (`/proc/<pid>/task/<tid>/children`; empty without
/// `/proc`). Public for the tests that look for the SUMO children of a run.
pub fn children(pid: u32) -> Vec<u32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("children")).ok())
        .flat_map(|s| {
            s.split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect::<Vec<u32>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_proc_net_tcp_lines() {
        let e = parse_tcp_line(
            "   3: 0100007F:A2C4 0100007F:1F90 01 00000000:00000000 00:00000000 00000000  \
             1000        0 1234567 1 0000000000000000 20 4 30 10 -1",
        )
        .unwrap();
        let lo = IpAddr::V4(Ipv4Addr::LOCALHOST);
        if cfg!(target_endian = "little") {
            assert_eq!(e.local, SocketAddr::new(lo, 0xA2C4));
            assert_eq!(e.remote, SocketAddr::new(lo, 0x1F90));
        }
        assert_eq!(e.state, ESTABLISHED);
        assert_eq!(e.inode, 1_234_567);
        let v6 = parse_endpoint("0000000000000000FFFF00000100007F:1F90").unwrap();
        if cfg!(target_endian = "little") {
            assert_eq!(v6.ip().to_canonical(), lo);
        }
        assert_eq!(parse_endpoint("zz:1"), None);
        assert_eq!(parse_tcp_line("  sl  local_address rem_address"), None);
    }

    #[test]
    fn finds_our_own_listener_and_not_a_foreign_one() {
        let l = std::net::TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
        let port = l.local_addr().unwrap().port();
        let me = std::process::id();
        if tcp_entries().is_none() {
            return; // no /proc here: nothing to check
        }
        assert_eq!(listener_owner(me, port), Owner::Ours);
        // Another process (here a child of ours, which holds none of our sockets: std opens
        // them close-on-exec) does not own it.
        let mut other = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        let owner = listener_owner(other.id(), port);
        let _ = other.kill();
        let _ = other.wait();
        assert_eq!(owner, Owner::Other);
        let c = std::net::TcpStream::connect(l.local_addr().unwrap()).unwrap();
        let (_s, _) = l.accept().unwrap();
        let owner = server_end_owner(me, c.local_addr().unwrap(), c.peer_addr().unwrap());
        assert_eq!(owner, Owner::Ours);
    }
}
