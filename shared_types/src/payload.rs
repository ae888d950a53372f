//! What every payload is besides its fields: its C layout as data, and the roles a type
//! plays on a topic (a sample of its own, a chunk header, a chunk element).
//!
//! [`layout!`](crate::layout) declares a payload's fields once, beside the struct: from it
//! come [`Payload::FIELDS`] (offsets, C types and counts, checked at compile time to cover
//! the struct without padding), the recordings' schemas, `kestrel echo`'s generic output
//! and the foreign-layout tests of the C header and the Python mirror.
//!
//! The `ZeroCopySend` derive and trait are iceoryx2's, from its two small helper crates:
//! this crate never links the transport.

use core::fmt::Debug;
use core::mem::MaybeUninit;

pub use iceoryx2_bb_derive_macros::ZeroCopySend;
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

use crate::Stamped;

/// One field of a payload's C layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The field's name, as in Rust, C and Python.
    pub name: &'static str,
    /// Byte offset in the struct.
    pub offset: usize,
    /// The C type of one element (`uint64_t`, `double`, `char`, …).
    pub c_type: &'static str,
    /// Elements: 1 for a scalar, N for an array.
    pub count: usize,
    /// Bytes of one element.
    pub elem_size: usize,
}

impl Field {
    /// The field of struct `S` whose element type is `F` (inferred from `get`, which is never
    /// called): what [`layout!`](crate::layout) writes for every field.
    pub const fn of<S, F: CType>(name: &'static str, offset: usize, _get: fn(&S) -> &F) -> Field {
        Field { name, offset, c_type: F::C_TYPE, count: F::COUNT, elem_size: F::ELEM_SIZE }
    }

    /// The same field with another C spelling of its element type (`char` for a UTF-8 byte
    /// string).
    pub const fn as_c(self, c_type: &'static str) -> Field {
        Field { c_type, ..self }
    }

    /// Bytes the field takes.
    pub const fn size(&self) -> usize {
        self.count * self.elem_size
    }
}

/// Rust field types with a C counterpart: integers, floats, and arrays of them.
pub trait CType {
    /// The C type of one element.
    const C_TYPE: &'static str;
    /// Elements.
    const COUNT: usize;
    /// Bytes of one element.
    const ELEM_SIZE: usize;
}

macro_rules! c_scalar {
    ($($t:ty => $c:literal),*) => {
        $(impl CType for $t {
            const C_TYPE: &'static str = $c;
            const COUNT: usize = 1;
            const ELEM_SIZE: usize = core::mem::size_of::<$t>();
        })*
    };
}
c_scalar!(u8 => "uint8_t", u16 => "uint16_t", u32 => "uint32_t", u64 => "uint64_t", i32 => "int32_t", i64 => "int64_t", f32 => "float", f64 => "double");

impl<T: CType, const N: usize> CType for [T; N] {
    const C_TYPE: &'static str = T::C_TYPE;
    const COUNT: usize = N * T::COUNT;
    const ELEM_SIZE: usize = T::ELEM_SIZE;
}

/// Bytes the fields take together: a payload without padding has its size.
pub const fn fields_size(fields: &[Field]) -> usize {
    let mut total = 0;
    let mut i = 0;
    while i < fields.len() {
        total += fields[i].size();
        i += 1;
    }
    total
}

/// The compact form of a payload with a fixed capacity of which only the first `count`
/// entries mean something (a scan of 4096 slots holding 681 returns): the bytes before the
/// arrays, then the first `count` entries of each array, each array whole before the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packing {
    /// Bytes before the arrays (they are kept whole).
    pub header_len: usize,
    /// Offset of the `uint32_t` count of valid entries (inside the header).
    pub count_offset: usize,
    /// Entries each array has room for.
    pub capacity: usize,
    /// The arrays, in memory order.
    pub arrays: &'static [Field],
}

/// A payload: a `#[repr(C)]` value that crosses process boundaries as its own bytes.
///
/// # Safety
/// Implement only through [`layout!`](crate::layout): the type is `#[repr(C)]`, made of
/// integers and floats and arrays of them, without padding ([`FIELDS`](Self::FIELDS) cover
/// its size, which the macro asserts), so its memory can be read as bytes and any bytes of
/// its size are a value of it.
pub unsafe trait Payload: ZeroCopySend + Debug + Send + Sync + Sized + 'static {
    /// The fields in memory order.
    const FIELDS: &'static [Field];
    /// How the payload is stored compactly, for types with a fixed capacity.
    const PACKING: Option<Packing> = None;

    /// The versioned type name (`kestrel.ImuSample.v1`): the iceoryx2 type name, which a
    /// foreign process gives to attach.
    fn versioned_name() -> &'static str {
        // SAFETY: type_name only returns the static string of the derive's attribute.
        unsafe { <Self as ZeroCopySend>::type_name() }
    }

    /// The field called `name`.
    fn field(name: &str) -> Option<Field> {
        Self::FIELDS.iter().copied().find(|f| f.name == name)
    }

    /// The value's memory.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: Payload types have no padding, so every byte is initialised.
        unsafe { core::slice::from_raw_parts((self as *const Self).cast::<u8>(), core::mem::size_of::<Self>()) }
    }

    /// The value's memory, writable: any bytes written leave a valid value.
    fn as_bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as above, and every bit pattern is a valid value.
        unsafe { core::slice::from_raw_parts_mut((self as *mut Self).cast::<u8>(), core::mem::size_of::<Self>()) }
    }
}

/// The memory of a run of payloads, back to back.
pub fn slice_bytes<T: Payload>(values: &[T]) -> &[u8] {
    // SAFETY: Payload types have no padding; a slice is contiguous.
    unsafe { core::slice::from_raw_parts(values.as_ptr().cast::<u8>(), core::mem::size_of_val(values)) }
}

/// A value of `T` read from the first `size_of::<T>()` bytes of `bytes` (which must be
/// that long), unaligned.
pub fn read_payload<T: Payload + Copy>(bytes: &[u8]) -> Option<T> {
    if bytes.len() < core::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: long enough, any bytes are a valid Payload value, the read is unaligned.
    Some(unsafe { bytes.as_ptr().cast::<T>().read_unaligned() })
}

/// A payload read in place from `bytes`, when they are exactly its size and aligned for it.
pub fn payload_ref<T: Payload>(bytes: &[u8]) -> Option<&T> {
    let aligned = (bytes.as_ptr() as usize).is_multiple_of(core::mem::align_of::<T>());
    if bytes.len() != core::mem::size_of::<T>() || !aligned {
        return None;
    }
    // SAFETY: size and alignment checked; any bytes of its size are a value of a Payload type.
    Some(unsafe { &*bytes.as_ptr().cast::<T>() })
}

/// A run of payloads read in place from `bytes`, when they are a whole number of them and
/// aligned.
pub fn payload_slice<T: Payload>(bytes: &[u8]) -> Option<&[T]> {
    let size = core::mem::size_of::<T>();
    let aligned = (bytes.as_ptr() as usize).is_multiple_of(core::mem::align_of::<T>());
    if !bytes.len().is_multiple_of(size) || !aligned {
        return None;
    }
    // SAFETY: whole elements, aligned, and any bytes are values of a Payload type.
    Some(unsafe { core::slice::from_raw_parts(bytes.as_ptr().cast::<T>(), bytes.len() / size) })
}

/// A reusable byte buffer aligned to 8 bytes, which is enough for every payload type, so
/// that a decoder can fill it and read payloads in place ([`payload_ref`]) without a copy.
#[derive(Debug, Default, Clone)]
pub struct AlignedBytes {
    words: Vec<u64>,
    len: usize,
}

impl AlignedBytes {
    /// The buffer as `len` bytes to write, growing it if needed (contents unspecified).
    pub fn resize(&mut self, len: usize) -> &mut [u8] {
        let words = len.div_ceil(8);
        if self.words.len() < words {
            self.words.resize(words, 0);
        }
        self.len = len;
        // SAFETY: the words cover `len` bytes; u64 has no invalid bit patterns.
        unsafe { core::slice::from_raw_parts_mut(self.words.as_mut_ptr().cast::<u8>(), len) }
    }

    /// The bytes written last.
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: `resize` made the words cover `len` bytes.
        unsafe { core::slice::from_raw_parts(self.words.as_ptr().cast::<u8>(), self.len) }
    }
}

/// A payload published as one sample per message.
pub trait SamplePayload: Payload + Stamped {
    /// An owned copy: the value itself, or a box for large types (a scan is 57 KB).
    type Owned: core::borrow::Borrow<Self> + core::borrow::BorrowMut<Self> + Clone + Debug + PartialEq + Send;

    /// An owned copy of `self`.
    fn to_owned_sample(&self) -> Self::Owned;

    /// An owned value of all zeros, for decoders to fill.
    fn zeroed() -> Self::Owned;

    /// Writes a copy of `self` into `slot` (shared memory) and returns it initialised, without
    /// a temporary on the stack.
    fn write_into<'a>(&self, slot: &'a mut MaybeUninit<Self>) -> &'a mut Self {
        // SAFETY: Payload values are plain bytes; the slot is exactly one value long.
        unsafe {
            core::ptr::copy_nonoverlapping(self, slot.as_mut_ptr(), 1);
            slot.assume_init_mut()
        }
    }
}

/// The header of a chunk topic: says how many elements follow.
pub trait ChunkHeader: Payload + Stamped + Copy + Default + PartialEq {
    /// Elements in the chunk.
    fn element_count(&self) -> u32;
}

/// An element of a chunk topic's slice.
pub trait ChunkElement: Payload + Copy + PartialEq {}

/// A copyable payload's [`SamplePayload`]: owned as itself.
macro_rules! copy_sample {
    ($($t:ty),*) => {
        $(impl $crate::SamplePayload for $t {
            type Owned = $t;
            fn to_owned_sample(&self) -> $t {
                *self
            }
            fn zeroed() -> $t {
                // SAFETY: every bit pattern, zeros too, is a value of a Payload type.
                unsafe { core::mem::MaybeUninit::<$t>::zeroed().assume_init() }
            }
        })*
    };
}
pub(crate) use copy_sample;

/// Declares a payload's fields in memory order (`field as "char"` to spell a byte string's
/// C type) and implements [`Payload`] with them; fails to compile when the fields do not
/// cover the struct exactly.
#[macro_export]
macro_rules! layout {
    ($t:ty { $($f:ident $(as $c:literal)?),* $(,)? } $(packing: $packing:expr)?) => {
        // SAFETY: repr(C), integer and float fields only (CType is implemented for nothing
        // else), and the assertion below proves there is no padding.
        unsafe impl $crate::Payload for $t {
            const FIELDS: &'static [$crate::Field] = &[
                $($crate::Field::of(stringify!($f), core::mem::offset_of!($t, $f), |s: &$t| &s.$f)$(.as_c($c))?),*
            ];
            $(const PACKING: Option<$crate::Packing> = Some($packing);)?
        }
        const _: () = assert!(
            $crate::payload::fields_size(<$t as $crate::Payload>::FIELDS) == core::mem::size_of::<$t>(),
            concat!("padding or a missing field in ", stringify!($t))
        );
    };
}
