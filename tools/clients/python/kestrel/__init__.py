"""Python clients of kestrel's shared memory.

`kestrel.types` mirrors the payloads (ctypes, byte for byte the Rust `#[repr(C)]` types of
crate kestrel-types; needs nothing but the standard library); `kestrel.bus` opens kestrel
services with the PyPI `iceoryx2` package and waits on their paired event services.
"""
