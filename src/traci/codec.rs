//! The TraCI wire format as pure functions: bytes in, values out, no I/O.
//!
//! A TraCI message is `int32 total_length` (including those 4 bytes) followed by commands.
//! Each command is `ubyte length, ubyte id, payload` when the whole command fits in 255
//! bytes, or `ubyte 0, int32 length, ubyte id, payload` otherwise (the long form; its length
//! counts the 0 byte and the 4 length bytes too). All integers are big-endian.
//!
//! The decoder treats every byte as untrusted: every length and count is checked against the
//! bytes actually present before anything is allocated, so garbage yields an error, never a
//! panic or an allocation larger than the input.

use std::fmt;

use super::constants as tc;

/// Why a byte sequence could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("truncated TraCI data: needed {needed} more byte(s) for {what} at offset {offset}")]
    Truncated {
        what: &'static str,
        offset: usize,
        needed: usize,
    },
    #[error("invalid TraCI data at offset {offset}: {detail}")]
    Invalid { offset: usize, detail: String },
}

pub type DecodeResult<T> = Result<T, DecodeError>;

/// A typed TraCI value as it travels on the wire (type byte + payload).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    UByte(u8),
    Byte(i8),
    Int(i32),
    Double(f64),
    String(String),
    StringList(Vec<String>),
    DoubleList(Vec<f64>),
    Compound(Vec<Value>),
    Position2D {
        x: f64,
        y: f64,
    },
    Position3D {
        x: f64,
        y: f64,
        z: f64,
    },
    RoadMap {
        road: String,
        pos: f64,
        lane: u8,
    },
    LonLat {
        lon: f64,
        lat: f64,
    },
    Polygon(Vec<(f64, f64)>),
    Color {
        r: u8,
        g: u8,
        b: u8,
        a: u8,
    },
    /// `vehicle.getNeighbors`: a compound-tagged list of untyped (id, distance) pairs.
    IdDistList(Vec<(String, f64)>),
}

impl Value {
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::UByte(_) => "ubyte",
            Value::Byte(_) => "byte",
            Value::Int(_) => "int",
            Value::Double(_) => "double",
            Value::String(_) => "string",
            Value::StringList(_) => "string list",
            Value::DoubleList(_) => "double list",
            Value::Compound(_) => "compound",
            Value::Position2D { .. } => "2D position",
            Value::Position3D { .. } => "3D position",
            Value::RoadMap { .. } => "road map position",
            Value::LonLat { .. } => "lon/lat position",
            Value::Polygon(_) => "polygon",
            Value::Color { .. } => "color",
            Value::IdDistList(_) => "(id, distance) list",
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Double(v) => Some(v),
            Value::Int(v) => Some(f64::from(v)),
            _ => None,
        }
    }

    pub fn as_i32(&self) -> Option<i32> {
        match *self {
            Value::Int(v) => Some(v),
            Value::UByte(v) => Some(i32::from(v)),
            Value::Byte(v) => Some(i32::from(v)),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self:?}")
    }
}

/// A cursor over untrusted bytes.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub fn is_empty(&self) -> bool {
        self.remaining() == 0
    }

    fn take(&mut self, n: usize, what: &'static str) -> DecodeResult<&'a [u8]> {
        if self.remaining() < n {
            return Err(DecodeError::Truncated {
                what,
                offset: self.pos,
                needed: n - self.remaining(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> DecodeResult<[u8; N]> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, what)?);
        Ok(out)
    }

    pub fn invalid(&self, detail: impl Into<String>) -> DecodeError {
        DecodeError::Invalid {
            offset: self.pos,
            detail: detail.into(),
        }
    }

    pub fn u8(&mut self) -> DecodeResult<u8> {
        Ok(self.array::<1>("ubyte")?[0])
    }

    pub fn i8(&mut self) -> DecodeResult<i8> {
        Ok(i8::from_be_bytes(self.array::<1>("byte")?))
    }

    pub fn i32(&mut self) -> DecodeResult<i32> {
        Ok(i32::from_be_bytes(self.array::<4>("int")?))
    }

    pub fn f64(&mut self) -> DecodeResult<f64> {
        Ok(f64::from_be_bytes(self.array::<8>("double")?))
    }

    /// A non-negative count, checked against what the remaining bytes can hold when every
    /// element takes at least `min_elem_size` bytes.
    pub fn count(&mut self, min_elem_size: usize, what: &'static str) -> DecodeResult<usize> {
        let start = self.pos;
        let n = self.i32()?;
        let n = usize::try_from(n).map_err(|_| DecodeError::Invalid {
            offset: start,
            detail: format!("negative {what} count {n}"),
        })?;
        if n.saturating_mul(min_elem_size.max(1)) > self.remaining() && min_elem_size > 0 {
            return Err(DecodeError::Truncated {
                what,
                offset: self.pos,
                needed: n * min_elem_size - self.remaining(),
            });
        }
        Ok(n)
    }

    pub fn string(&mut self) -> DecodeResult<String> {
        let n = self.count(1, "string")?;
        let start = self.pos;
        let bytes = self.take(n, "string")?;
        String::from_utf8(bytes.to_vec()).map_err(|e| DecodeError::Invalid {
            offset: start,
            detail: format!("string is not UTF-8: {e}"),
        })
    }

    pub fn string_list(&mut self) -> DecodeResult<Vec<String>> {
        let n = self.count(4, "string list")?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(self.string()?);
        }
        Ok(out)
    }

    /// A command or subscription-response length: one byte, or 0 and an int32 (long form).
    /// Returns the length of the whole entry including the length field itself.
    pub fn length(&mut self) -> DecodeResult<(usize, usize)> {
        let b = self.u8()?;
        if b != 0 {
            return Ok((usize::from(b), 1));
        }
        let start = self.pos;
        let n = self.i32()?;
        let n = usize::try_from(n).map_err(|_| DecodeError::Invalid {
            offset: start,
            detail: format!("negative command length {n}"),
        })?;
        Ok((n, 5))
    }

    /// Reads one typed value (type byte + payload).
    pub fn value(&mut self) -> DecodeResult<Value> {
        let ty = self.u8()?;
        self.value_of_type(ty, 0)
    }

    fn value_of_type(&mut self, ty: u8, depth: usize) -> DecodeResult<Value> {
        // Compounds nest; bound the recursion so hostile input cannot overflow the stack.
        const MAX_DEPTH: usize = 16;
        Ok(match ty {
            tc::TYPE_UBYTE => Value::UByte(self.u8()?),
            tc::TYPE_BYTE => Value::Byte(self.i8()?),
            tc::TYPE_INTEGER => Value::Int(self.i32()?),
            tc::TYPE_DOUBLE => Value::Double(self.f64()?),
            tc::TYPE_STRING => Value::String(self.string()?),
            tc::TYPE_STRINGLIST => Value::StringList(self.string_list()?),
            tc::TYPE_DOUBLELIST => {
                let n = self.count(8, "double list")?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.f64()?);
                }
                Value::DoubleList(v)
            }
            tc::TYPE_COMPOUND => {
                if depth >= MAX_DEPTH {
                    return Err(self.invalid("compound nested too deeply"));
                }
                // Each element has at least a type byte and one payload byte.
                let n = self.count(2, "compound")?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    let t = self.u8()?;
                    v.push(self.value_of_type(t, depth + 1)?);
                }
                Value::Compound(v)
            }
            tc::POSITION_2D => Value::Position2D {
                x: self.f64()?,
                y: self.f64()?,
            },
            tc::POSITION_3D => Value::Position3D {
                x: self.f64()?,
                y: self.f64()?,
                z: self.f64()?,
            },
            tc::POSITION_LON_LAT => Value::LonLat {
                lon: self.f64()?,
                lat: self.f64()?,
            },
            tc::POSITION_ROADMAP => Value::RoadMap {
                road: self.string()?,
                pos: self.f64()?,
                lane: self.u8()?,
            },
            tc::TYPE_POLYGON => {
                // One length byte, or 0 followed by an int32 for long polygons.
                let short = self.u8()?;
                let n = if short == 0 {
                    self.count(16, "polygon")?
                } else {
                    usize::from(short)
                };
                if n * 16 > self.remaining() {
                    return Err(DecodeError::Truncated {
                        what: "polygon",
                        offset: self.pos,
                        needed: n * 16 - self.remaining(),
                    });
                }
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push((self.f64()?, self.f64()?));
                }
                Value::Polygon(v)
            }
            tc::TYPE_COLOR => {
                let [r, g, b, a] = self.array::<4>("color")?;
                Value::Color { r, g, b, a }
            }
            other => return Err(self.invalid(format!("unknown value type 0x{other:02x}"))),
        })
    }

    /// `vehicle.getNeighbors`' reply: the TYPE_COMPOUND byte, an int32 count, then untyped
    /// (string, double) pairs.
    pub fn id_dist_list(&mut self) -> DecodeResult<Value> {
        let ty = self.u8()?;
        if ty != tc::TYPE_COMPOUND {
            return Err(self.invalid(format!(
                "expected compound (0x0f) for neighbour list, found 0x{ty:02x}"
            )));
        }
        let n = self.count(12, "neighbour list")?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push((self.string()?, self.f64()?));
        }
        Ok(Value::IdDistList(v))
    }

    /// The value of variable `var` in the reply of a getter of `domain` (the get command id),
    /// where a few variables use a non-standard layout.
    pub fn var_value(&mut self, domain: u8, var: u8) -> DecodeResult<Value> {
        match (domain, var) {
            (tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_NEIGHBORS) => self.id_dist_list(),
            (tc::CMD_GET_SIM_VARIABLE, tc::VAR_COLLISIONS) => self.collision_list(),
            _ => self.value(),
        }
    }

    /// `simulation.getCollisions`' reply: TYPE_COMPOUND, an int32 SUMO does not keep in step
    /// with the payload, a typed int n, then 9 typed fields per collision. Returned as
    /// `Compound([Int(n), field, ...])`.
    pub fn collision_list(&mut self) -> DecodeResult<Value> {
        let ty = self.u8()?;
        if ty != tc::TYPE_COMPOUND {
            return Err(self.invalid(format!(
                "expected compound (0x0f) for collisions, found 0x{ty:02x}"
            )));
        }
        let _declared = self.i32()?;
        let n = match self.value()? {
            Value::Int(n) => {
                usize::try_from(n).map_err(|_| self.invalid("negative collision count"))?
            }
            other => {
                return Err(self.invalid(format!(
                    "expected the collision count, found a {}",
                    other.type_name()
                )))
            }
        };
        // Each collision has 9 typed fields of at least 5 bytes.
        if n.saturating_mul(45) > self.remaining() {
            return Err(DecodeError::Truncated {
                what: "collision list",
                offset: self.pos,
                needed: n * 45 - self.remaining(),
            });
        }
        let mut v = Vec::with_capacity(1 + 9 * n);
        v.push(Value::Int(n as i32));
        for _ in 0..9 * n {
            v.push(self.value()?);
        }
        Ok(Value::Compound(v))
    }
}

/// Appends big-endian TraCI encodings to a byte buffer.
#[derive(Debug, Default, Clone)]
pub struct Writer {
    pub buf: Vec<u8>,
}

impl Writer {
    pub fn new() -> Self {
        Writer { buf: Vec::new() }
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn i8(&mut self, v: i8) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }

    /// Strings longer than `i32::MAX` bytes cannot be expressed in TraCI; callers never build
    /// such strings (IDs and file names), so the length saturates instead of failing.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.i32(len_i32(s.len()));
        self.buf.extend_from_slice(s.as_bytes());
        self
    }

    pub fn string_list(&mut self, items: &[impl AsRef<str>]) -> &mut Self {
        self.i32(len_i32(items.len()));
        for s in items {
            self.string(s.as_ref());
        }
        self
    }

    /// Writes a typed value: its type byte followed by its payload.
    pub fn value(&mut self, v: &Value) -> &mut Self {
        match v {
            Value::UByte(x) => self.u8(tc::TYPE_UBYTE).u8(*x),
            Value::Byte(x) => self.u8(tc::TYPE_BYTE).i8(*x),
            Value::Int(x) => self.u8(tc::TYPE_INTEGER).i32(*x),
            Value::Double(x) => self.u8(tc::TYPE_DOUBLE).f64(*x),
            Value::String(s) => self.u8(tc::TYPE_STRING).string(s),
            Value::StringList(l) => self.u8(tc::TYPE_STRINGLIST).string_list(l),
            Value::DoubleList(l) => {
                self.u8(tc::TYPE_DOUBLELIST).i32(len_i32(l.len()));
                for x in l {
                    self.f64(*x);
                }
                self
            }
            Value::Compound(items) => {
                self.u8(tc::TYPE_COMPOUND).i32(len_i32(items.len()));
                for item in items {
                    self.value(item);
                }
                self
            }
            Value::Position2D { x, y } => self.u8(tc::POSITION_2D).f64(*x).f64(*y),
            Value::Position3D { x, y, z } => self.u8(tc::POSITION_3D).f64(*x).f64(*y).f64(*z),
            Value::LonLat { lon, lat } => self.u8(tc::POSITION_LON_LAT).f64(*lon).f64(*lat),
            Value::RoadMap { road, pos, lane } => self
                .u8(tc::POSITION_ROADMAP)
                .string(road)
                .f64(*pos)
                .u8(*lane),
            Value::Polygon(points) => {
                self.u8(tc::TYPE_POLYGON);
                if points.len() <= 255 && !points.is_empty() {
                    self.u8(points.len() as u8);
                } else {
                    self.u8(0).i32(len_i32(points.len()));
                }
                for (x, y) in points {
                    self.f64(*x).f64(*y);
                }
                self
            }
            Value::Color { r, g, b, a } => self.u8(tc::TYPE_COLOR).u8(*r).u8(*g).u8(*b).u8(*a),
            Value::IdDistList(items) => {
                self.u8(tc::TYPE_COMPOUND).i32(len_i32(items.len()));
                for (id, d) in items {
                    self.string(id).f64(*d);
                }
                self
            }
        }
    }
}

fn len_i32(n: usize) -> i32 {
    i32::try_from(n).unwrap_or(i32::MAX)
}

/// One command: its id and its payload (everything after the id byte).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Command {
    pub id: u8,
    pub payload: Vec<u8>,
}

impl Command {
    pub fn new(id: u8, payload: Vec<u8>) -> Self {
        Command { id, payload }
    }

    /// Appends this command with the short header if it fits in 255 bytes, else the long one.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let short_len = self.payload.len() + 2;
        if short_len <= 255 {
            out.push(short_len as u8);
        } else {
            out.push(0);
            out.extend_from_slice(&len_i32(self.payload.len() + 6).to_be_bytes());
        }
        out.push(self.id);
        out.extend_from_slice(&self.payload);
    }
}

/// Encodes a whole message (length prefix + commands) for the socket.
pub fn encode_message<'a>(commands: impl IntoIterator<Item = &'a Command>, out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&[0, 0, 0, 0]);
    for c in commands {
        c.encode_into(out);
    }
    let total = len_i32(out.len() - start);
    out[start..start + 4].copy_from_slice(&total.to_be_bytes());
}

/// A command as read back: its id and the bytes of its body (after the id byte).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCommand<'a> {
    pub id: u8,
    pub body: &'a [u8],
}

/// Reads one length-prefixed command (or subscription response) from `r`.
pub fn read_command<'a>(r: &mut Reader<'a>) -> DecodeResult<RawCommand<'a>> {
    let start = r.position();
    let (len, header) = r.length()?;
    if len < header + 1 {
        return Err(DecodeError::Invalid {
            offset: start,
            detail: format!("command length {len} is shorter than its own header"),
        });
    }
    let id = r.u8()?;
    let body = r.take(len - header - 1, "command body")?;
    Ok(RawCommand { id, body })
}

/// Splits a message body (without the 4-byte total length) into its commands.
pub fn decode_commands(body: &[u8]) -> DecodeResult<Vec<RawCommand<'_>>> {
    let mut r = Reader::new(body);
    let mut out = Vec::new();
    while !r.is_empty() {
        out.push(read_command(&mut r)?);
    }
    Ok(out)
}

/// Reads the 4-byte total length of a message and returns how many body bytes follow.
pub fn decode_message_length(header: [u8; 4]) -> DecodeResult<usize> {
    let total = i32::from_be_bytes(header);
    if total < 4 {
        return Err(DecodeError::Invalid {
            offset: 0,
            detail: format!("message length {total} is smaller than its 4-byte header"),
        });
    }
    Ok(total as usize - 4)
}

/// Splits a whole message (with its 4-byte length) into commands; used by tests and fuzzing.
pub fn decode_message(bytes: &[u8]) -> DecodeResult<Vec<RawCommand<'_>>> {
    let mut r = Reader::new(bytes);
    let header = r.array::<4>("message length")?;
    let n = decode_message_length(header)?;
    let body = r.take(n, "message body")?;
    if !r.is_empty() {
        return Err(r.invalid(format!("{} trailing byte(s) after message", r.remaining())));
    }
    decode_commands(body)
}

/// The status part every reply to a command starts with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    pub command: u8,
    pub result: u8,
    pub description: String,
}

impl Status {
    pub fn is_ok(&self) -> bool {
        self.result == tc::RTYPE_OK
    }

    pub fn encode(&self) -> Command {
        let mut w = Writer::new();
        w.u8(self.result).string(&self.description);
        Command::new(self.command, w.buf)
    }
}

/// Reads a status response (`len, command id, result ubyte, description string`).
pub fn read_status(r: &mut Reader<'_>) -> DecodeResult<Status> {
    let raw = read_command(r)?;
    let mut b = Reader::new(raw.body);
    let result = b.u8()?;
    let description = b.string()?;
    if !b.is_empty() {
        return Err(b.invalid("trailing bytes in status response"));
    }
    Ok(Status {
        command: raw.id,
        result,
        description,
    })
}
