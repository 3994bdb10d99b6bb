//! b-CAP VARIANTs: the typed values that travel as call arguments and return values
//! (docs/hardware.md, "The protocol as trepan speaks it"), and their little-endian encoding.

use super::CodecError;

/// VARIANT type codes (`vt`).
pub mod vt {
    /// No value.
    pub const EMPTY: u16 = 0;
    /// SQL-style null.
    pub const NULL: u16 = 1;
    /// i16.
    pub const I2: u16 = 2;
    /// i32.
    pub const I4: u16 = 3;
    /// f32.
    pub const R4: u16 = 4;
    /// f64.
    pub const R8: u16 = 5;
    /// Currency: i64 in units of 1/10000.
    pub const CY: u16 = 6;
    /// OLE date: f64 days since 1899-12-30.
    pub const DATE: u16 = 7;
    /// UTF-16LE string with a byte-length prefix.
    pub const BSTR: u16 = 8;
    /// An HRESULT as a value.
    pub const ERROR: u16 = 10;
    /// 16-bit boolean: true is −1.
    pub const BOOL: u16 = 11;
    /// A VARIANT (only as an array element type).
    pub const VARIANT: u16 = 12;
    /// i8.
    pub const I1: u16 = 16;
    /// u8.
    pub const UI1: u16 = 17;
    /// u16.
    pub const UI2: u16 = 18;
    /// u32.
    pub const UI4: u16 = 19;
    /// i64.
    pub const I8: u16 = 20;
    /// u64.
    pub const UI8: u16 = 21;
    /// Flag: an array of the element type in the low bits.
    pub const ARRAY: u16 = 0x2000;
}

/// Nested VARIANT arrays deeper than this are refused (a packet cannot make the decoder recurse
/// without bound).
pub const MAX_DEPTH: usize = 8;

/// One b-CAP value.
#[derive(Debug, Clone, PartialEq)]
pub enum Variant {
    /// VT_EMPTY: no value (commands without a parameter send this).
    Empty,
    /// VT_NULL.
    Null,
    /// VT_I1.
    I1(i8),
    /// VT_I2.
    I2(i16),
    /// VT_I4.
    I4(i32),
    /// VT_I8.
    I8(i64),
    /// VT_UI1.
    Ui1(u8),
    /// VT_UI2.
    Ui2(u16),
    /// VT_UI4.
    Ui4(u32),
    /// VT_UI8.
    Ui8(u64),
    /// VT_R4.
    R4(f32),
    /// VT_R8.
    R8(f64),
    /// VT_CY, in units of 1/10000.
    Cy(i64),
    /// VT_DATE, OLE days.
    Date(f64),
    /// VT_ERROR.
    Error(i32),
    /// VT_BOOL.
    Bool(bool),
    /// VT_BSTR.
    Bstr(String),
    /// `VT_ARRAY | element type`.
    Array(Array),
}

/// A homogeneous array (`VT_ARRAY | vt`).
#[derive(Debug, Clone, PartialEq)]
pub enum Array {
    /// i8 elements.
    I1(Vec<i8>),
    /// i16 elements.
    I2(Vec<i16>),
    /// i32 elements.
    I4(Vec<i32>),
    /// i64 elements.
    I8(Vec<i64>),
    /// u8 elements (raw bytes).
    Ui1(Vec<u8>),
    /// u16 elements.
    Ui2(Vec<u16>),
    /// u32 elements.
    Ui4(Vec<u32>),
    /// u64 elements.
    Ui8(Vec<u64>),
    /// f32 elements.
    R4(Vec<f32>),
    /// f64 elements.
    R8(Vec<f64>),
    /// Currency elements.
    Cy(Vec<i64>),
    /// Date elements.
    Date(Vec<f64>),
    /// HRESULT elements.
    Error(Vec<i32>),
    /// Boolean elements.
    Bool(Vec<bool>),
    /// Strings, each with its own length.
    Bstr(Vec<String>),
    /// Nested VARIANTs, each `[vt][count][data]` without an argument length.
    Variant(Vec<Variant>),
}

/// Reads a packet body front to back; every read names what it wanted when the bytes run out.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// Offset of `bytes[0]` in the packet, for error messages.
    base: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(bytes: &'a [u8], base: usize) -> Self {
        Self {
            bytes,
            pos: 0,
            base,
        }
    }

    pub(crate) fn offset(&self) -> usize {
        self.base + self.pos
    }

    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    pub(crate) fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CodecError> {
        if self.remaining() < n {
            return Err(CodecError::Truncated {
                what,
                offset: self.offset(),
                needed: n,
                available: self.remaining(),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub(crate) fn array<const N: usize>(
        &mut self,
        what: &'static str,
    ) -> Result<[u8; N], CodecError> {
        Ok(self.take(N, what)?.try_into().expect("took N bytes"))
    }

    pub(crate) fn u16(&mut self, what: &'static str) -> Result<u16, CodecError> {
        self.array(what).map(u16::from_le_bytes)
    }

    pub(crate) fn u32(&mut self, what: &'static str) -> Result<u32, CodecError> {
        self.array(what).map(u32::from_le_bytes)
    }

    /// Refuses a count whose elements (at least `min_size` bytes each) cannot fit in what is
    /// left, before anything is allocated for them.
    fn check_count(&self, count: u32, min_size: usize, offset: usize) -> Result<usize, CodecError> {
        let count_usize = count as usize;
        match count_usize.checked_mul(min_size) {
            Some(bytes) if bytes <= self.remaining() => Ok(count_usize),
            _ => Err(CodecError::CountOverflow {
                count,
                offset,
                available: self.remaining(),
            }),
        }
    }
}

fn put_header(out: &mut Vec<u8>, vt: u16, count: u32) {
    out.extend_from_slice(&vt.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
}

fn put_bstr(out: &mut Vec<u8>, s: &str) {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    for unit in s.encode_utf16() {
        out.extend_from_slice(&unit.to_le_bytes());
    }
    let len = (out.len() - start - 4) as u32;
    out[start..start + 4].copy_from_slice(&len.to_le_bytes());
}

fn get_bstr(r: &mut Reader<'_>) -> Result<String, CodecError> {
    let offset = r.offset();
    let len = r.u32("BSTR length")?;
    if len % 2 != 0 {
        return Err(CodecError::OddBstrLength { len, offset });
    }
    let bytes = r.take(len as usize, "BSTR characters")?;
    let units = bytes
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]));
    char::decode_utf16(units)
        .collect::<Result<String, _>>()
        .map_err(|_| CodecError::InvalidUtf16 { offset })
}

fn bool_bytes(b: bool) -> [u8; 2] {
    if b { [0xFF, 0xFF] } else { [0, 0] }
}

// The fixed-size numeric types, once: their Variant and Array cases, type code and byte width.
macro_rules! numeric_types {
    ($( $case:ident($ty:ty) = $vt:ident ),* $(,)?) => {
        impl Variant {
            fn put_numeric(&self, out: &mut Vec<u8>) -> bool {
                match self {
                    $( Variant::$case(x) => {
                        put_header(out, vt::$vt, 1);
                        out.extend_from_slice(&x.to_le_bytes());
                    } )*
                    _ => return false,
                }
                true
            }

            fn get_numeric(code: u16, r: &mut Reader<'_>) -> Result<Option<Variant>, CodecError> {
                $( if code == vt::$vt {
                    return Ok(Some(Variant::$case(<$ty>::from_le_bytes(r.array("VARIANT data")?))));
                } )*
                Ok(None)
            }
        }

        impl Array {
            fn put_numeric(&self, out: &mut Vec<u8>) -> bool {
                match self {
                    $( Array::$case(xs) => {
                        put_header(out, vt::$vt | vt::ARRAY, xs.len() as u32);
                        for x in xs {
                            out.extend_from_slice(&x.to_le_bytes());
                        }
                    } )*
                    _ => return false,
                }
                true
            }

            fn get_numeric(
                code: u16,
                count: u32,
                offset: usize,
                r: &mut Reader<'_>,
            ) -> Result<Option<Array>, CodecError> {
                $( if code == vt::$vt {
                    let n = r.check_count(count, size_of::<$ty>(), offset)?;
                    let mut xs = Vec::with_capacity(n);
                    for _ in 0..n {
                        xs.push(<$ty>::from_le_bytes(r.array("array element")?));
                    }
                    return Ok(Some(Array::$case(xs)));
                } )*
                Ok(None)
            }

            /// The element type code.
            pub fn element_vt(&self) -> u16 {
                match self {
                    $( Array::$case(_) => vt::$vt, )*
                    Array::Bool(_) => vt::BOOL,
                    Array::Bstr(_) => vt::BSTR,
                    Array::Variant(_) => vt::VARIANT,
                }
            }

            /// Number of elements.
            pub fn len(&self) -> usize {
                match self {
                    $( Array::$case(xs) => xs.len(), )*
                    Array::Bool(xs) => xs.len(),
                    Array::Bstr(xs) => xs.len(),
                    Array::Variant(xs) => xs.len(),
                }
            }
        }
    };
}

numeric_types! {
    I1(i8) = I1, I2(i16) = I2, I4(i32) = I4, I8(i64) = I8,
    Ui1(u8) = UI1, Ui2(u16) = UI2, Ui4(u32) = UI4, Ui8(u64) = UI8,
    R4(f32) = R4, R8(f64) = R8, Cy(i64) = CY, Date(f64) = DATE, Error(i32) = ERROR,
}

impl Array {
    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Variant {
    /// The type code as it goes on the wire.
    pub fn vt(&self) -> u16 {
        match self {
            Variant::Empty => vt::EMPTY,
            Variant::Null => vt::NULL,
            Variant::I1(_) => vt::I1,
            Variant::I2(_) => vt::I2,
            Variant::I4(_) => vt::I4,
            Variant::I8(_) => vt::I8,
            Variant::Ui1(_) => vt::UI1,
            Variant::Ui2(_) => vt::UI2,
            Variant::Ui4(_) => vt::UI4,
            Variant::Ui8(_) => vt::UI8,
            Variant::R4(_) => vt::R4,
            Variant::R8(_) => vt::R8,
            Variant::Cy(_) => vt::CY,
            Variant::Date(_) => vt::DATE,
            Variant::Error(_) => vt::ERROR,
            Variant::Bool(_) => vt::BOOL,
            Variant::Bstr(_) => vt::BSTR,
            Variant::Array(a) => vt::ARRAY | a.element_vt(),
        }
    }

    /// Appends `[vt][count][data]`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        if self.put_numeric(out) {
            return;
        }
        match self {
            Variant::Empty | Variant::Null => put_header(out, self.vt(), 1),
            Variant::Bool(b) => {
                put_header(out, vt::BOOL, 1);
                out.extend_from_slice(&bool_bytes(*b));
            }
            Variant::Bstr(s) => {
                put_header(out, vt::BSTR, 1);
                put_bstr(out, s);
            }
            Variant::Array(a) => {
                if a.put_numeric(out) {
                    return;
                }
                put_header(out, self.vt(), a.len() as u32);
                match a {
                    Array::Bool(xs) => xs
                        .iter()
                        .for_each(|&b| out.extend_from_slice(&bool_bytes(b))),
                    Array::Bstr(xs) => xs.iter().for_each(|s| put_bstr(out, s)),
                    Array::Variant(xs) => xs.iter().for_each(|v| v.encode_into(out)),
                    _ => unreachable!("numeric arrays are written above"),
                }
            }
            _ => unreachable!("numeric scalars are written above"),
        }
    }

    /// Reads one `[vt][count][data]`.
    pub(crate) fn decode(r: &mut Reader<'_>, depth: usize) -> Result<Variant, CodecError> {
        let offset = r.offset();
        if depth > MAX_DEPTH {
            return Err(CodecError::TooDeep { offset });
        }
        let code = r.u16("VARIANT type")?;
        let count = r.u32("VARIANT count")?;
        if code & vt::ARRAY != 0 {
            let element = code & !vt::ARRAY;
            if let Some(a) = Array::get_numeric(element, count, offset, r)? {
                return Ok(Variant::Array(a));
            }
            let array = match element {
                vt::BOOL => {
                    let n = r.check_count(count, 2, offset)?;
                    let mut xs = Vec::with_capacity(n);
                    for _ in 0..n {
                        xs.push(r.u16("array element")? != 0);
                    }
                    Array::Bool(xs)
                }
                vt::BSTR => {
                    let n = r.check_count(count, 4, offset)?;
                    let mut xs = Vec::with_capacity(n);
                    for _ in 0..n {
                        xs.push(get_bstr(r)?);
                    }
                    Array::Bstr(xs)
                }
                vt::VARIANT => {
                    let n = r.check_count(count, 6, offset)?;
                    let mut xs = Vec::with_capacity(n);
                    for _ in 0..n {
                        xs.push(Variant::decode(r, depth + 1)?);
                    }
                    Array::Variant(xs)
                }
                _ => return Err(CodecError::UnknownType { vt: code, offset }),
            };
            return Ok(Variant::Array(array));
        }
        let scalar_count_ok = match code {
            vt::EMPTY | vt::NULL => count <= 1,
            _ => count == 1,
        };
        if !scalar_count_ok {
            return Err(CodecError::BadScalarCount {
                vt: code,
                count,
                offset,
            });
        }
        if let Some(v) = Variant::get_numeric(code, r)? {
            return Ok(v);
        }
        Ok(match code {
            vt::EMPTY => Variant::Empty,
            vt::NULL => Variant::Null,
            vt::BOOL => Variant::Bool(r.u16("VARIANT data")? != 0),
            vt::BSTR => Variant::Bstr(get_bstr(r)?),
            _ => return Err(CodecError::UnknownType { vt: code, offset }),
        })
    }

    /// A handle or count: I4, UI4 (DENSO's ROS 2 driver sends handles as UI4), I2 or UI2.
    pub fn as_i32(&self) -> Option<i32> {
        match *self {
            Variant::I4(x) => Some(x),
            Variant::Ui4(x) => Some(x as i32),
            Variant::I2(x) => Some(x.into()),
            Variant::Ui2(x) => Some(x.into()),
            _ => None,
        }
    }

    /// A numeric array as f64 (R8, R4, I4 arrays, or a VARIANT array of numbers).
    pub fn as_f64s(&self) -> Option<Vec<f64>> {
        match self {
            Variant::Array(Array::R8(xs)) => Some(xs.clone()),
            Variant::Array(Array::R4(xs)) => Some(xs.iter().map(|&x| x.into()).collect()),
            Variant::Array(Array::I4(xs)) => Some(xs.iter().map(|&x| x.into()).collect()),
            Variant::Array(Array::Variant(xs)) => xs.iter().map(Variant::as_f64).collect(),
            _ => None,
        }
    }

    /// A numeric scalar as f64.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Variant::R8(x) => Some(x),
            Variant::R4(x) => Some(x.into()),
            Variant::I4(x) => Some(x.into()),
            Variant::I2(x) => Some(x.into()),
            Variant::Ui4(x) => Some(x.into()),
            _ => None,
        }
    }

    /// The string of a BSTR.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Variant::Bstr(s) => Some(s),
            _ => None,
        }
    }
}

impl From<&str> for Variant {
    fn from(s: &str) -> Self {
        Variant::Bstr(s.to_owned())
    }
}
