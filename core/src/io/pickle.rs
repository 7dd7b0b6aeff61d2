//! A restricted reader for Python pickles (protocols 2–5).
//!
//! Label files published by Uni-RLHF / Clean-Offline-RLHF and Preference Transformer are
//! pickles of numpy arrays or of plain lists. Unpickling them with Python executes whatever
//! globals the file names; this reader instead understands only the opcodes those files use
//! and a fixed list of numpy globals, and it *interprets* them — nothing is ever called. Any
//! other global or opcode is an error.
//!
//! This module depends only on `std` and `thiserror`, so the fuzz target in `fuzz/` can
//! compile it on its own.

use std::collections::HashMap;
use std::fmt;

/// Limits that keep a hostile or corrupt file from exhausting memory.
const MAX_STACK: usize = 1 << 16;
const MAX_MEMO: usize = 1 << 20;
/// Largest array (bytes) this reader will build: labels and indices are a few hundred KiB.
const MAX_ARRAY_BYTES: usize = 1 << 30;
/// Budget for values copied by memo and DUP opcodes (in nodes + bytes/64): a few MEMOIZEs of
/// a growing list would otherwise cost quadratic time on a hostile file.
const MAX_COPY_WORK: usize = 1 << 22;

/// Why a pickle could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PickleError {
    /// The byte stream ended in the middle of an opcode or before STOP.
    #[error("truncated pickle: needed {needed} more byte(s) at offset {offset}")]
    Truncated {
        /// Offset where more bytes were needed.
        offset: usize,
        /// How many bytes were missing.
        needed: usize,
    },
    /// An opcode this reader does not implement (it never guesses).
    #[error("unsupported pickle opcode 0x{opcode:02x} ({name}) at offset {offset}")]
    UnknownOpcode {
        /// Offset of the opcode.
        offset: usize,
        /// The opcode byte.
        opcode: u8,
        /// Its name in Python's pickletools, when it is a known opcode.
        name: &'static str,
    },
    /// A global outside the allow-list; it is never resolved or executed.
    #[error("forbidden global `{module}.{name}` at offset {offset}: only numpy array reconstruction is allowed")]
    ForbiddenGlobal {
        /// Offset of the GLOBAL / STACK_GLOBAL opcode.
        offset: usize,
        /// Module name from the file.
        module: String,
        /// Attribute name from the file.
        name: String,
    },
    /// The opcodes are known but their operands make no sense (stack underflow, wrong types).
    #[error("malformed pickle at offset {offset}: {reason}")]
    Malformed {
        /// Offset of the offending opcode.
        offset: usize,
        /// What was wrong.
        reason: String,
    },
    /// A numpy array this reader cannot represent (object dtype, big-endian, too large…).
    #[error("unsupported numpy array at offset {offset}: {reason}")]
    UnsupportedArray {
        /// Offset of the BUILD opcode.
        offset: usize,
        /// What was unsupported.
        reason: String,
    },
}

/// Element type of a numpy array this reader can decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    /// `bool` (`?`), one byte each.
    Bool,
    /// Signed integers of 1, 2, 4 or 8 bytes.
    Int(u8),
    /// Unsigned integers of 1, 2, 4 or 8 bytes.
    UInt(u8),
    /// IEEE floats of 4 or 8 bytes.
    Float(u8),
}

impl DType {
    fn parse(code: &str) -> Option<DType> {
        let (kind, size) = code.split_at(1);
        let size: u8 = if size.is_empty() {
            1
        } else {
            size.parse().ok()?
        };
        match (kind, size) {
            ("b", 1) if code == "b1" => Some(DType::Bool),
            ("?", 1) => Some(DType::Bool),
            ("i", 1 | 2 | 4 | 8) => Some(DType::Int(size)),
            ("u", 1 | 2 | 4 | 8) => Some(DType::UInt(size)),
            ("f", 4 | 8) => Some(DType::Float(size)),
            _ => None,
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::Bool => 1,
            DType::Int(s) | DType::UInt(s) | DType::Float(s) => s as usize,
        }
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DType::Bool => write!(f, "bool"),
            DType::Int(s) => write!(f, "int{}", 8 * *s as u32),
            DType::UInt(s) => write!(f, "uint{}", 8 * *s as u32),
            DType::Float(s) => write!(f, "float{}", 8 * *s as u32),
        }
    }
}

/// A decoded numpy array: little-endian raw data, C order.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Element type.
    pub dtype: DType,
    /// Shape, outermost first.
    pub shape: Vec<usize>,
    /// Raw little-endian element bytes in C order.
    pub data: Vec<u8>,
}

impl NdArray {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True when the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Elements converted to `i64`; `None` for float or bool arrays.
    pub fn to_i64(&self) -> Option<Vec<i64>> {
        let s = self.dtype.size();
        let chunks = self.data.chunks_exact(s);
        match self.dtype {
            DType::Int(_) => Some(chunks.map(sign_extend).collect()),
            DType::UInt(8) => chunks
                .map(|c| i64::try_from(u64::from_le_bytes(c.try_into().ok()?)).ok())
                .collect(),
            DType::UInt(_) => Some(chunks.map(|c| zero_extend(c) as i64).collect()),
            _ => None,
        }
    }

    /// Elements converted to `f64` (integers and bools are widened).
    pub fn to_f64(&self) -> Vec<f64> {
        let s = self.dtype.size();
        let chunks = self.data.chunks_exact(s);
        match self.dtype {
            DType::Float(4) => chunks
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
                .collect(),
            DType::Float(_) => chunks
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect(),
            DType::Bool => chunks.map(|c| (c[0] != 0) as u8 as f64).collect(),
            DType::Int(_) => chunks.map(|c| sign_extend(c) as f64).collect(),
            DType::UInt(_) => chunks.map(|c| zero_extend(c) as f64).collect(),
        }
    }
}

fn zero_extend(c: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b[..c.len()].copy_from_slice(c);
    u64::from_le_bytes(b)
}

fn sign_extend(c: &[u8]) -> i64 {
    let neg = c.last().is_some_and(|x| x & 0x80 != 0);
    let mut b = [if neg { 0xff } else { 0 }; 8];
    b[..c.len()].copy_from_slice(c);
    i64::from_le_bytes(b)
}

/// A value produced by the restricted reader.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Python `None`.
    None,
    /// Python `bool`.
    Bool(bool),
    /// Python `int` that fits in 64 bits.
    Int(i64),
    /// Python `float`.
    Float(f64),
    /// Python `str`.
    Str(String),
    /// Python `bytes`.
    Bytes(Vec<u8>),
    /// Python `list`.
    List(Vec<Value>),
    /// Python `tuple`.
    Tuple(Vec<Value>),
    /// Python `dict` with its items in file order.
    Dict(Vec<(Value, Value)>),
    /// A numpy array.
    Array(NdArray),
    /// Internal: an allowed global, only meaningful as the callable of REDUCE.
    #[doc(hidden)]
    Global(Allowed),
    /// Internal: a numpy dtype under construction.
    #[doc(hidden)]
    DTypeObj(DTypeObj),
    /// Internal: an ndarray created by `_reconstruct`, waiting for BUILD.
    #[doc(hidden)]
    PendingArray,
}

impl Value {
    /// A short type name for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Array(_) => "numpy.ndarray",
            Value::Global(_) => "global",
            Value::DTypeObj(_) => "numpy.dtype",
            Value::PendingArray => "numpy.ndarray (unbuilt)",
        }
    }
}

/// The only globals a file may name.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Allowed {
    /// `numpy.core.multiarray._reconstruct` (also `numpy._core…` in numpy 2).
    Reconstruct,
    /// `numpy.ndarray`, only as the first argument of `_reconstruct`.
    NdArrayType,
    /// `numpy.dtype`.
    DType,
    /// `_codecs.encode`, used by protocol-2 pickles to carry bytes as latin-1 text.
    CodecsEncode,
}

/// A numpy dtype as reconstructed from `dtype(code, align, copy)` + BUILD state.
#[doc(hidden)]
#[derive(Debug, Clone, PartialEq)]
pub struct DTypeObj {
    code: String,
    byteorder: char,
}

fn allowed_global(module: &str, name: &str) -> Option<Allowed> {
    match (module, name) {
        ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct") => {
            Some(Allowed::Reconstruct)
        }
        ("numpy", "ndarray") => Some(Allowed::NdArrayType),
        ("numpy", "dtype") => Some(Allowed::DType),
        ("_codecs", "encode") => Some(Allowed::CodecsEncode),
        _ => None,
    }
}

fn opcode_name(op: u8) -> &'static str {
    match op {
        b'(' => "MARK",
        b'.' => "STOP",
        b'0' => "POP",
        b'2' => "DUP",
        b'F' => "FLOAT",
        b'I' => "INT",
        b'J' => "BININT",
        b'K' => "BININT1",
        b'L' => "LONG",
        b'M' => "BININT2",
        b'N' => "NONE",
        b'P' => "PERSID",
        b'Q' => "BINPERSID",
        b'R' => "REDUCE",
        b'S' => "STRING",
        b'T' => "BINSTRING",
        b'U' => "SHORT_BINSTRING",
        b'V' => "UNICODE",
        b'X' => "BINUNICODE",
        b'a' => "APPEND",
        b'b' => "BUILD",
        b'c' => "GLOBAL",
        b'd' => "DICT",
        b'}' => "EMPTY_DICT",
        b'e' => "APPENDS",
        b'g' => "GET",
        b'h' => "BINGET",
        b'i' => "INST",
        b'j' => "LONG_BINGET",
        b'l' => "LIST",
        b']' => "EMPTY_LIST",
        b'o' => "OBJ",
        b'p' => "PUT",
        b'q' => "BINPUT",
        b'r' => "LONG_BINPUT",
        b's' => "SETITEM",
        b't' => "TUPLE",
        b')' => "EMPTY_TUPLE",
        b'u' => "SETITEMS",
        b'G' => "BINFLOAT",
        0x80 => "PROTO",
        0x81 => "NEWOBJ",
        0x82 => "EXT1",
        0x83 => "EXT2",
        0x84 => "EXT4",
        0x85 => "TUPLE1",
        0x86 => "TUPLE2",
        0x87 => "TUPLE3",
        0x88 => "NEWTRUE",
        0x89 => "NEWFALSE",
        0x8a => "LONG1",
        0x8b => "LONG4",
        0x8c => "SHORT_BINUNICODE",
        0x8d => "BINUNICODE8",
        0x8e => "BINBYTES8",
        0x8f => "EMPTY_SET",
        0x90 => "ADDITEMS",
        0x91 => "FROZENSET",
        0x92 => "NEWOBJ_EX",
        0x93 => "STACK_GLOBAL",
        0x94 => "MEMOIZE",
        0x95 => "FRAME",
        0x96 => "BYTEARRAY8",
        0x97 => "NEXT_BUFFER",
        0x98 => "READONLY_BUFFER",
        b'B' => "BINBYTES",
        b'C' => "SHORT_BINBYTES",
        _ => "not a pickle opcode",
    }
}

struct Machine<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Offset of the opcode being executed, for error messages.
    at: usize,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: HashMap<u32, Value>,
    /// Copy work spent so far, against [`MAX_COPY_WORK`].
    work: usize,
}

/// Reads one pickled object from `bytes`, refusing anything outside the allow-list.
pub fn read(bytes: &[u8]) -> Result<Value, PickleError> {
    Machine {
        buf: bytes,
        pos: 0,
        at: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        work: 0,
    }
    .run()
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], PickleError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(PickleError::Truncated {
                offset: self.pos,
                needed: n.saturating_sub(self.buf.len() - self.pos),
            }),
        }
    }

    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, PickleError> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Result<u32, PickleError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Result<u64, PickleError> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }
    fn len64(&mut self) -> Result<usize, PickleError> {
        let n = self.u64()?;
        usize::try_from(n).map_err(|_| self.malformed(format!("length {n} does not fit")))
    }
    fn line(&mut self) -> Result<&'a str, PickleError> {
        let rest = &self.buf[self.pos..];
        let nl = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or(PickleError::Truncated {
                offset: self.pos,
                needed: 1,
            })?;
        let s = &rest[..nl];
        self.pos += nl + 1;
        std::str::from_utf8(s).map_err(|_| self.malformed("text operand is not UTF-8"))
    }

    fn malformed(&self, reason: impl Into<String>) -> PickleError {
        PickleError::Malformed {
            offset: self.at,
            reason: reason.into(),
        }
    }

    fn push(&mut self, v: Value) -> Result<(), PickleError> {
        if self.stack.len() >= MAX_STACK {
            return Err(self.malformed("stack too deep"));
        }
        self.stack.push(v);
        Ok(())
    }

    fn pop(&mut self) -> Result<Value, PickleError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.malformed("stack underflow"));
        }
        Ok(self.stack.pop().expect("checked non-empty"))
    }

    fn top(&mut self) -> Result<&mut Value, PickleError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.malformed("stack underflow"));
        }
        Ok(self.stack.last_mut().expect("checked non-empty"))
    }

    fn pop_mark(&mut self) -> Result<Vec<Value>, PickleError> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| self.malformed("no MARK on the stack"))?;
        Ok(self.stack.split_off(m))
    }

    /// Charges the cost of copying `v` against the budget; call it *before* cloning.
    fn charge(&mut self, cost: usize) -> Result<(), PickleError> {
        self.work = self.work.saturating_add(cost);
        if self.work > MAX_COPY_WORK {
            return Err(
                self.malformed("too much copying through the memo (hostile or corrupt file)")
            );
        }
        Ok(())
    }

    fn memo_put(&mut self, key: u32) -> Result<(), PickleError> {
        if self.memo.len() >= MAX_MEMO {
            return Err(self.malformed("memo too large"));
        }
        let left = MAX_COPY_WORK.saturating_sub(self.work) + 1;
        let cost = weight(self.top()?, left);
        self.charge(cost)?;
        let v = self.top()?.clone();
        self.memo.insert(key, v);
        Ok(())
    }

    fn memo_get(&mut self, key: u32) -> Result<(), PickleError> {
        let left = MAX_COPY_WORK.saturating_sub(self.work) + 1;
        let cost = self
            .memo
            .get(&key)
            .map(|v| weight(v, left))
            .ok_or_else(|| self.malformed(format!("memo key {key} was never stored")))?;
        self.charge(cost)?;
        let v = self.memo[&key].clone();
        self.push(v)
    }

    fn global(&mut self, module: &str, name: &str) -> Result<(), PickleError> {
        match allowed_global(module, name) {
            Some(g) => self.push(Value::Global(g)),
            None => Err(PickleError::ForbiddenGlobal {
                offset: self.at,
                module: module.to_string(),
                name: name.to_string(),
            }),
        }
    }

    fn string(&self, b: &[u8]) -> Result<Value, PickleError> {
        std::str::from_utf8(b)
            .map(|s| Value::Str(s.to_string()))
            .map_err(|_| self.malformed("string is not UTF-8"))
    }

    fn run(mut self) -> Result<Value, PickleError> {
        loop {
            self.at = self.pos;
            let op = self.u8()?;
            match op {
                0x80 => {
                    let proto = self.u8()?;
                    if proto > 5 {
                        return Err(self.malformed(format!("pickle protocol {proto} is unknown")));
                    }
                }
                0x95 => {
                    // FRAME: a length hint only; the bytes follow inline.
                    self.u64()?;
                }
                b'.' => {
                    let v = self.pop()?;
                    if let Value::Global(_) | Value::DTypeObj(_) | Value::PendingArray = v {
                        return Err(self.malformed(format!("result is a bare {}", v.type_name())));
                    }
                    return Ok(v);
                }
                b'(' => self.marks.push(self.stack.len()),
                b'0' => {
                    self.pop()?;
                }
                b'2' => {
                    let left = MAX_COPY_WORK.saturating_sub(self.work) + 1;
                    let cost = weight(self.top()?, left);
                    self.charge(cost)?;
                    let v = self.top()?.clone();
                    self.push(v)?;
                }
                b'N' => self.push(Value::None)?,
                0x88 => self.push(Value::Bool(true))?,
                0x89 => self.push(Value::Bool(false))?,
                b'J' => {
                    let v = self.u32()? as i32 as i64;
                    self.push(Value::Int(v))?
                }
                b'K' => {
                    let v = self.u8()? as i64;
                    self.push(Value::Int(v))?
                }
                b'M' => {
                    let v = self.u16()? as i64;
                    self.push(Value::Int(v))?
                }
                0x8a => {
                    let n = self.u8()? as usize;
                    let b = self.take(n)?;
                    if n > 8 {
                        return Err(self.malformed("integer wider than 64 bits"));
                    }
                    let v = if n == 0 { 0 } else { sign_extend(b) };
                    self.push(Value::Int(v))?
                }
                b'G' => {
                    let b = self.take(8)?;
                    let v = f64::from_be_bytes(b.try_into().expect("8 bytes"));
                    self.push(Value::Float(v))?
                }
                b'I' => {
                    // Protocol-0 INT: "01"/"00" are the bools of protocol 0.
                    let line = self.line()?;
                    let v = match line {
                        "01" => Value::Bool(true),
                        "00" => Value::Bool(false),
                        s => Value::Int(
                            s.parse()
                                .map_err(|_| self.malformed(format!("bad INT {s:?}")))?,
                        ),
                    };
                    self.push(v)?
                }
                0x8c => {
                    let n = self.u8()? as usize;
                    let b = self.take(n)?;
                    let v = self.string(b)?;
                    self.push(v)?
                }
                b'X' => {
                    let n = self.u32()? as usize;
                    let b = self.take(n)?;
                    let v = self.string(b)?;
                    self.push(v)?
                }
                0x8d => {
                    let n = self.len64()?;
                    let b = self.take(n)?;
                    let v = self.string(b)?;
                    self.push(v)?
                }
                b'C' => {
                    let n = self.u8()? as usize;
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b))?
                }
                b'B' => {
                    let n = self.u32()? as usize;
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b))?
                }
                0x8e => {
                    let n = self.len64()?;
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b))?
                }
                b')' => self.push(Value::Tuple(Vec::new()))?,
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop()?);
                    }
                    items.reverse();
                    self.push(Value::Tuple(items))?
                }
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Value::Tuple(items))?
                }
                b']' => self.push(Value::List(Vec::new()))?,
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Value::List(items))?
                }
                b'a' => {
                    let v = self.pop()?;
                    match self.top()? {
                        Value::List(l) => l.push(v),
                        other => {
                            let t = other.type_name();
                            return Err(self.malformed(format!("APPEND to a {t}")));
                        }
                    }
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    match self.top()? {
                        Value::List(l) => l.extend(items),
                        other => {
                            let t = other.type_name();
                            return Err(self.malformed(format!("APPENDS to a {t}")));
                        }
                    }
                }
                b'}' => self.push(Value::Dict(Vec::new()))?,
                b'd' => {
                    let items = self.pop_mark()?;
                    let d = pairs(items).ok_or_else(|| self.malformed("odd DICT items"))?;
                    self.push(Value::Dict(d))?
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    match self.top()? {
                        Value::Dict(d) => d.push((k, v)),
                        other => {
                            let t = other.type_name();
                            return Err(self.malformed(format!("SETITEM on a {t}")));
                        }
                    }
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    let kv = pairs(items).ok_or_else(|| self.malformed("odd SETITEMS items"))?;
                    match self.top()? {
                        Value::Dict(d) => d.extend(kv),
                        other => {
                            let t = other.type_name();
                            return Err(self.malformed(format!("SETITEMS on a {t}")));
                        }
                    }
                }
                0x94 => {
                    let k = self.memo.len() as u32;
                    self.memo_put(k)?
                }
                b'q' => {
                    let k = self.u8()? as u32;
                    self.memo_put(k)?
                }
                b'r' => {
                    let k = self.u32()?;
                    self.memo_put(k)?
                }
                b'h' => {
                    let k = self.u8()? as u32;
                    self.memo_get(k)?
                }
                b'j' => {
                    let k = self.u32()?;
                    self.memo_get(k)?
                }
                b'c' => {
                    let module = self.line()?.to_string();
                    let name = self.line()?.to_string();
                    self.global(&module, &name)?
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    match (module, name) {
                        (Value::Str(m), Value::Str(n)) => self.global(&m, &n)?,
                        _ => return Err(self.malformed("STACK_GLOBAL needs two strings")),
                    }
                }
                b'R' => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    let v = self.reduce(func, args)?;
                    self.push(v)?
                }
                b'b' => {
                    let state = self.pop()?;
                    let obj = self.pop()?;
                    let v = self.build(obj, state)?;
                    self.push(v)?
                }
                other => {
                    return Err(PickleError::UnknownOpcode {
                        offset: self.at,
                        opcode: other,
                        name: opcode_name(other),
                    })
                }
            }
        }
    }

    fn reduce(&self, func: Value, args: Value) -> Result<Value, PickleError> {
        let Value::Tuple(args) = args else {
            return Err(self.malformed("REDUCE arguments are not a tuple"));
        };
        match func {
            Value::Global(Allowed::Reconstruct) => match args.as_slice() {
                [Value::Global(Allowed::NdArrayType), Value::Tuple(_), Value::Bytes(_)] => {
                    Ok(Value::PendingArray)
                }
                _ => Err(self.malformed("_reconstruct must be called as (ndarray, (0,), b'b')")),
            },
            Value::Global(Allowed::DType) => match args.as_slice() {
                [Value::Str(code), ..] if args.len() <= 3 => Ok(Value::DTypeObj(DTypeObj {
                    code: code.clone(),
                    byteorder: '=',
                })),
                _ => Err(self.malformed("dtype must be called as (code, align, copy)")),
            },
            Value::Global(Allowed::CodecsEncode) => match args.as_slice() {
                [Value::Str(text), Value::Str(enc)] if enc == "latin1" || enc == "latin-1" => {
                    // latin-1 maps each code point < 256 to one byte.
                    text.chars()
                        .map(|c| u8::try_from(c as u32).ok())
                        .collect::<Option<Vec<u8>>>()
                        .map(Value::Bytes)
                        .ok_or_else(|| self.malformed("latin-1 text has a code point > 255"))
                }
                _ => Err(self.malformed("_codecs.encode is allowed only as (str, 'latin1')")),
            },
            other => Err(self.malformed(format!("REDUCE on a {}", other.type_name()))),
        }
    }

    fn build(&self, obj: Value, state: Value) -> Result<Value, PickleError> {
        let Value::Tuple(st) = state else {
            return Err(self.malformed("BUILD state is not a tuple"));
        };
        match obj {
            Value::DTypeObj(mut d) => {
                // (version, byteorder, subarray, names, fields, elsize, alignment, flags)
                match st.get(1) {
                    Some(Value::Str(b)) if b.len() == 1 => {
                        d.byteorder = b.chars().next().expect("one char")
                    }
                    _ => return Err(self.malformed("dtype state has no byte order")),
                }
                if st.get(2).is_some_and(|v| *v != Value::None)
                    || st.get(3).is_some_and(|v| *v != Value::None)
                {
                    return Err(PickleError::UnsupportedArray {
                        offset: self.at,
                        reason: "structured or sub-array dtypes are not supported".into(),
                    });
                }
                Ok(Value::DTypeObj(d))
            }
            Value::PendingArray => {
                // (version, shape, dtype, is_fortran, raw)
                let (shape, dtype, fortran, raw) = match st.as_slice() {
                    [Value::Int(_), shape, dtype, fortran, raw] => (shape, dtype, fortran, raw),
                    _ => return Err(self.malformed("ndarray state must have 5 fields")),
                };
                let unsupported = |reason: String| PickleError::UnsupportedArray {
                    offset: self.at,
                    reason,
                };
                let Value::Tuple(dims) = shape else {
                    return Err(self.malformed("ndarray shape is not a tuple"));
                };
                let shape = dims
                    .iter()
                    .map(|d| match d {
                        Value::Int(n) if *n >= 0 => Ok(*n as usize),
                        _ => Err(self.malformed("ndarray shape entry is not a count")),
                    })
                    .collect::<Result<Vec<usize>, _>>()?;
                let Value::DTypeObj(d) = dtype else {
                    return Err(self.malformed("ndarray dtype is not a numpy.dtype"));
                };
                let dt = DType::parse(&d.code)
                    .ok_or_else(|| unsupported(format!("dtype {:?}", d.code)))?;
                if d.byteorder == '>' && dt.size() > 1 {
                    return Err(unsupported("big-endian data".into()));
                }
                let fortran = matches!(fortran, Value::Bool(true));
                if fortran && shape.len() > 1 {
                    return Err(unsupported("Fortran-ordered arrays".into()));
                }
                let Value::Bytes(raw) = raw else {
                    return Err(unsupported(format!(
                        "raw data is a {} (object arrays are not supported)",
                        raw.type_name()
                    )));
                };
                let n = shape
                    .iter()
                    .try_fold(1usize, |a, &d| a.checked_mul(d))
                    .and_then(|n| n.checked_mul(dt.size()))
                    .filter(|&b| b <= MAX_ARRAY_BYTES)
                    .ok_or_else(|| unsupported(format!("shape {shape:?} is too large")))?;
                if n != raw.len() {
                    return Err(self.malformed(format!(
                        "ndarray of shape {shape:?} and {dt} needs {n} bytes, file has {}",
                        raw.len()
                    )));
                }
                Ok(Value::Array(NdArray {
                    dtype: dt,
                    shape,
                    data: raw.clone(),
                }))
            }
            other => Err(self.malformed(format!("BUILD on a {}", other.type_name()))),
        }
    }
}

/// Size of `v` in nodes plus bytes/64, counting at most up to `cap`.
fn weight(v: &Value, cap: usize) -> usize {
    let mut total = 0usize;
    let mut stack = vec![v];
    while let Some(x) = stack.pop() {
        total += 1;
        match x {
            Value::Str(s) => total += s.len() / 64,
            Value::Bytes(b) => total += b.len() / 64,
            Value::Array(a) => total += a.data.len() / 64,
            Value::List(l) | Value::Tuple(l) => stack.extend(l.iter()),
            Value::Dict(d) => {
                for (k, v) in d {
                    stack.push(k);
                    stack.push(v);
                }
            }
            _ => {}
        }
        if total >= cap {
            return total;
        }
    }
    total
}

fn pairs(items: Vec<Value>) -> Option<Vec<(Value, Value)>> {
    if !items.len().is_multiple_of(2) {
        return None;
    }
    let mut it = items.into_iter();
    let mut out = Vec::new();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes of `pickle.dumps(np.array([0, -1, 1], dtype=np.int64), protocol=4)`,
    /// written out opcode by opcode following the fixtures' layout.
    fn numpy_i8_pickle(values: &[i64]) -> Vec<u8> {
        let mut b = vec![0x80, 4];
        let s = |b: &mut Vec<u8>, t: &str| {
            b.push(0x8c);
            b.push(t.len() as u8);
            b.extend_from_slice(t.as_bytes());
        };
        s(&mut b, "numpy.core.multiarray");
        s(&mut b, "_reconstruct");
        b.push(0x93);
        s(&mut b, "numpy");
        s(&mut b, "ndarray");
        b.push(0x93);
        b.extend_from_slice(&[b'K', 0, 0x85, b'C', 1, b'b', 0x87, b'R']);
        b.push(b'(');
        b.extend_from_slice(&[b'K', 1]);
        b.push(b'M');
        b.extend_from_slice(&(values.len() as u16).to_le_bytes());
        b.push(0x85);
        s(&mut b, "numpy");
        s(&mut b, "dtype");
        b.push(0x93);
        s(&mut b, "i8");
        b.extend_from_slice(&[0x89, 0x88, 0x87, b'R']);
        b.push(b'(');
        b.extend_from_slice(&[b'K', 3]);
        s(&mut b, "<");
        b.extend_from_slice(b"NNNJ");
        b.extend_from_slice(&(-1i32).to_le_bytes());
        b.push(b'J');
        b.extend_from_slice(&(-1i32).to_le_bytes());
        b.extend_from_slice(&[b'K', 0, b't', b'b', 0x89, b'B']);
        b.extend_from_slice(&((values.len() * 8) as u32).to_le_bytes());
        for v in values {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(b"tb.");
        b
    }

    #[test]
    fn reads_numpy_int64_vector() {
        let v = read(&numpy_i8_pickle(&[0, -1, 1, 7])).unwrap();
        let Value::Array(a) = v else { panic!("{v:?}") };
        assert_eq!(a.shape, vec![4]);
        assert_eq!(a.dtype, DType::Int(8));
        assert_eq!(a.to_i64().unwrap(), vec![0, -1, 1, 7]);
    }

    #[test]
    fn reads_plain_int_list() {
        // pickle.dumps([1, 0, -1, 300], protocol=4) without the FRAME.
        let b = [
            0x80, 4, b']', 0x94, b'(', b'K', 1, b'K', 0, b'J', 0xff, 0xff, 0xff, 0xff, b'M', 0x2c,
            0x01, b'e', b'.',
        ];
        assert_eq!(
            read(&b).unwrap(),
            Value::List(vec![
                Value::Int(1),
                Value::Int(0),
                Value::Int(-1),
                Value::Int(300)
            ])
        );
    }

    #[test]
    fn forbidden_global_is_refused_not_run() {
        // The classic exploit: os.system("echo pwned") via GLOBAL + REDUCE.
        let b = b"\x80\x02cos\nsystem\nq\x00X\x0a\x00\x00\x00echo pwned\x85R.";
        match read(b) {
            Err(PickleError::ForbiddenGlobal { module, name, .. }) => {
                assert_eq!((module.as_str(), name.as_str()), ("os", "system"))
            }
            other => panic!("expected ForbiddenGlobal, got {other:?}"),
        }
        let b = b"\x80\x04\x8c\x08builtins\x8c\x04eval\x93.";
        assert!(matches!(read(b), Err(PickleError::ForbiddenGlobal { .. })));
    }

    #[test]
    fn unknown_opcode_names_itself() {
        // NEWOBJ (0x81) is a real opcode, but not one this reader runs.
        match read(&[0x80, 4, b')', 0x81, b'.']) {
            Err(PickleError::UnknownOpcode {
                opcode,
                name,
                offset,
            }) => {
                assert_eq!((opcode, name, offset), (0x81, "NEWOBJ", 3))
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            read(&[0x80, 4, 0xff]),
            Err(PickleError::UnknownOpcode { opcode: 0xff, .. })
        ));
    }

    #[test]
    fn truncation_is_an_error_everywhere() {
        let full = numpy_i8_pickle(&[1, 2, 3]);
        for cut in 0..full.len() {
            let r = read(&full[..cut]);
            assert!(r.is_err(), "prefix of {cut} bytes was accepted");
        }
    }

    #[test]
    fn array_size_must_match_raw_bytes() {
        let mut b = numpy_i8_pickle(&[1, 2]);
        // Claim 3 elements while the raw data holds 2: find the BININT2 count (2) and bump it.
        let pos = b.windows(3).position(|w| w == [b'M', 2, 0]).unwrap();
        b[pos + 1] = 3;
        assert!(matches!(read(&b), Err(PickleError::Malformed { .. })));
    }

    #[test]
    fn stack_underflow_is_malformed() {
        assert!(matches!(
            read(&[0x80, 4, b'.']),
            Err(PickleError::Malformed { .. })
        ));
        assert!(matches!(
            read(&[0x80, 4, b'(', b'K', 1, b'a', b'.']),
            Err(PickleError::Malformed { .. })
        ));
    }

    #[test]
    fn memo_copy_bomb_is_stopped() {
        // A list that is memoised and fetched back again and again: quadratic copying.
        let mut b = vec![0x80, 4, b']'];
        for _ in 0..200 {
            b.extend_from_slice(&[b'(', b'K', 1, b'K', 2, b'K', 3, b'e']);
        }
        for _ in 0..40_000 {
            b.extend_from_slice(&[0x94, b'h', 0, b'a']);
        }
        b.push(b'.');
        let t = std::time::Instant::now();
        let r = read(&b);
        assert!(matches!(r, Err(PickleError::Malformed { .. })), "{r:?}");
        assert!(t.elapsed().as_secs() < 20, "took {:?}", t.elapsed());
    }

    #[test]
    fn sign_extension() {
        assert_eq!(sign_extend(&[0xff]), -1);
        assert_eq!(sign_extend(&[0x7f]), 127);
        assert_eq!(sign_extend(&[0x00, 0x80]), -32768);
        assert_eq!(zero_extend(&[0xff, 0xff]), 65535);
    }
}
