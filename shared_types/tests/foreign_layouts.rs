//! The foreign mirrors of the payloads must describe exactly the Rust layout: the C header
//! `include/kestrel_types.h` (compiled by a real C compiler) and the Python ctypes module
//! `tools/clients/python/kestrel/types.py` (run by a real Python) print every size and offset.

use std::mem::{align_of, offset_of, size_of};
use std::path::Path;
use std::process::Command;

use kestrel_types::*;

macro_rules! fields {
    ($out:ident, $t:ident, $c:literal, [$($f:ident),*]) => {
        $out.push((format!("{}.size", $c), size_of::<$t>()));
        $out.push((format!("{}.align", $c), align_of::<$t>()));
        $( $out.push((format!("{}.{}", $c, stringify!($f)), offset_of!($t, $f))); )*
    };
}

/// Size, alignment and every field's offset of a payload, from its one field table; a type
/// already in `out` is not added twice.
fn payload<T: Payload>(out: &mut Vec<(String, usize)>) {
    let c = format!("kestrel_{}", T::versioned_name().trim_start_matches("kestrel.").trim_end_matches(".v1"));
    if out.iter().any(|(k, _)| *k == format!("{c}.size")) {
        return;
    }
    out.push((format!("{c}.size"), size_of::<T>()));
    out.push((format!("{c}.align"), align_of::<T>()));
    for f in T::FIELDS {
        out.push((format!("{c}.{}", f.name), f.offset));
    }
}

/// Every payload type the topic table names, then the request-response payloads.
fn rust_layout() -> Vec<(String, usize)> {
    struct Layouts<'a>(&'a mut Vec<(String, usize)>);
    impl TopicVisitor for Layouts<'_> {
        type Output = ();
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>) {
            payload::<T>(self.0);
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>) {
            payload::<H>(self.0);
            payload::<E>(self.0);
        }
    }
    let mut v = Vec::new();
    for t in Topic::ALL {
        t.visit(Layouts(&mut v));
    }
    // The request-response payloads are no topic's.
    fields!(v, MapSaveRequest, "kestrel_MapSaveRequest", [path]);
    fields!(v, MapSaveResponse, "kestrel_MapSaveResponse", [ok, reserved, points, message]);
    v
}

#[test]
fn c_header_matches_rust_layout() {
    let expected = rust_layout();
    let mut program =
        String::from("#include <stdio.h>\n#include <stddef.h>\n#include \"kestrel_types.h\"\nint main(void) {\n");
    for (key, _) in &expected {
        let (ty, field) = key.split_once('.').expect("type.field");
        let expr = match field {
            "size" => format!("sizeof({ty})"),
            "align" => format!("_Alignof({ty})"),
            f => format!("offsetof({ty}, {f})"),
        };
        program.push_str(&format!("    printf(\"{key} %zu\\n\", (size_t){expr});\n"));
    }
    program.push_str("    return 0;\n}\n");

    let dir = tempfile::tempdir().expect("temp dir");
    let src = dir.path().join("layout.c");
    let exe = dir.path().join("layout");
    std::fs::write(&src, program).expect("write C program");
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("include");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .arg("-I")
        .arg(&include)
        .status()
        .expect("a C compiler (cc) is needed to check the header");
    assert!(status.success(), "the header does not compile");
    let out = Command::new(&exe).output().expect("run layout program");
    let printed = String::from_utf8_lossy(&out.stdout);
    let c: Vec<(String, usize)> = printed
        .lines()
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').expect("key value");
            (k.to_string(), v.parse().expect("number"))
        })
        .collect();
    assert_eq!(c, expected);
}

#[test]
fn python_ctypes_mirrors_match_rust_layout() {
    let expected = rust_layout();
    let python_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/clients/python");
    let script = r#"
import ctypes, sys
sys.path.insert(0, sys.argv[1])
import kestrel.types as t
for key in sys.argv[2:]:
    ty, field = key.split(".")
    cls = getattr(t, ty.removeprefix("kestrel_"))
    if field == "size":
        v = ctypes.sizeof(cls)
    elif field == "align":
        v = ctypes.alignment(cls)
    else:
        v = getattr(cls, field).offset
    print(key, v)
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&python_dir)
        .args(expected.iter().map(|(k, _)| k.as_str()))
        .output()
        .expect("python3 is needed to check the Python mirrors");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let printed = String::from_utf8_lossy(&out.stdout);
    let py: Vec<(String, usize)> = printed
        .lines()
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').expect("key value");
            (k.to_string(), v.parse().expect("number"))
        })
        .collect();
    assert_eq!(py, expected);
}

#[test]
fn python_type_names_and_topics_match_rust() {
    let python_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/clients/python");
    let script = "import sys; sys.path.insert(0, sys.argv[1]); import kestrel.types as t\n\
for path, (payload, header) in t.TOPICS.items(): print(path, payload.type_name(), header.type_name() if header else '-')\n\
for n in ['MapSaveRequest','MapSaveResponse']: print(getattr(t, n).type_name())";
    let out = Command::new("python3").arg("-c").arg(script).arg(&python_dir).output().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut rust: Vec<String> = Topic::ALL
        .iter()
        .map(|t| format!("{} {} {}", t.path(), t.payload_type_name(), t.header_type_name().unwrap_or("-")))
        .collect();
    // SAFETY: type_name only returns a static string.
    rust.extend(unsafe { [MapSaveRequest::type_name(), MapSaveResponse::type_name()] }.map(String::from));
    let printed = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        printed.lines().collect::<Vec<_>>(),
        rust,
        "tools/clients/python/kestrel/types.py TOPICS follows the topic table"
    );
}
