//! The foreign mirrors of the payloads must describe exactly the Rust layout: the C header
//! `include/kestrel_types.h` (compiled by a real C compiler) and the Python ctypes module
//! `tools/python/kestrel/types.py` (run by a real Python) print every size and offset.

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

fn rust_layout() -> Vec<(String, usize)> {
    let mut v = Vec::new();
    fields!(
        v,
        ImuSample,
        "kestrel_ImuSample",
        [stamp_ns, device_stamp_ns, seq, gyro_rad_s, accel_m_s2, mag_ut, temperature_c, flags, reserved]
    );
    fields!(
        v,
        LidarScan,
        "kestrel_LidarScan",
        [
            stamp_ns,
            device_stamp_ns,
            seq,
            duration_ns,
            point_count,
            flags,
            time_offset_ns,
            angle_rad,
            range_m,
            intensity
        ]
    );
    fields!(
        v,
        Pose,
        "kestrel_Pose",
        [
            stamp_ns,
            seq,
            imu_seq,
            world_from_body,
            position_m,
            velocity_m_s,
            source_stamp_ns,
            motion_state,
            correction_epoch
        ]
    );
    fields!(
        v,
        PoseChunkHeader,
        "kestrel_PoseChunkHeader",
        [seq, first_stamp_ns, last_stamp_ns, pose_count, correction_epoch, chunk_index, chunk_count]
    );
    fields!(
        v,
        MotionEvent,
        "kestrel_MotionEvent",
        [
            stamp_ns,
            seq,
            event_time_ns,
            phase_start_ns,
            velocity_removed_m_s,
            kind,
            source,
            correction_epoch,
            phase_samples,
            reserved
        ]
    );
    fields!(v, WorldPoint, "kestrel_WorldPoint", [position_m, intensity]);
    fields!(
        v,
        PointChunkHeader,
        "kestrel_PointChunkHeader",
        [seq, first_stamp_ns, last_stamp_ns, scan_seq, frame, point_count, correction_epoch, reserved]
    );
    fields!(
        v,
        Health,
        "kestrel_Health",
        [stamp_ns, seq, frames_ok, checksum_errors, resyncs, reconnects, dropped, state, reserved, source]
    );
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

    let dir = std::env::temp_dir().join(format!("kestrel-c-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let src = dir.join("layout.c");
    let exe = dir.join("layout");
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
    let python_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/python");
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
fn python_type_names_match_rust() {
    use iceoryx2::prelude::ZeroCopySend;
    let python_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/python");
    let script = "import sys; sys.path.insert(0, sys.argv[1]); import kestrel.types as t\n\
for n in ['ImuSample','LidarScan','Pose','PoseChunkHeader','MotionEvent','WorldPoint','PointChunkHeader','Health','MapSaveRequest','MapSaveResponse']: print(getattr(t, n).type_name())";
    let out = Command::new("python3").arg("-c").arg(script).arg(&python_dir).output().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // SAFETY: type_name only returns a static string.
    let rust = unsafe {
        [
            ImuSample::type_name(),
            LidarScan::type_name(),
            Pose::type_name(),
            PoseChunkHeader::type_name(),
            MotionEvent::type_name(),
            WorldPoint::type_name(),
            PointChunkHeader::type_name(),
            Health::type_name(),
            MapSaveRequest::type_name(),
            MapSaveResponse::type_name(),
        ]
    };
    let printed = String::from_utf8_lossy(&out.stdout);
    assert_eq!(printed.lines().collect::<Vec<_>>(), rust);
}
