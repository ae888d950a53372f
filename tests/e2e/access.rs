//! Access for users other than the pipeline's: the kestrel group's members subscribe,
//! everybody else is refused with a message that says why (issue 18, item 10).
//!
//! As root only (CI is): the test makes a group and three users of its own and removes them
//! at the end, however it ends. iceoryx2's root directory is the test's own (`/tmp/kta<pid>`,
//! by a `config/iceoryx2.toml` in the processes' working directory), made as
//! `config/systemd/kestrel.tmpfiles.conf` makes `/tmp/iceoryx2`: setgid 2770, root and the
//! test's group. The pipeline runs as a user whose primary group is that group (the units'
//! `User=kestrel Group=kestrel`); the member's primary group is its own, so that what it makes
//! in /dev/shm would get the wrong group if the patched iceoryx2-cal did not give it the
//! root directory's.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use kestrel_tests::*;
use serde_json::Value;

/// The test's group and users, removed on drop (after the processes, declared later, are
/// gone: `userdel` refuses a user with live processes).
struct Users {
    group: String,
    /// Runs the pipeline; primary group `group`.
    daemon: String,
    /// A member of `group` by a supplementary group; primary group its own.
    member: String,
    /// Not a member.
    outsider: String,
}

impl Users {
    fn create() -> Users {
        let id = std::process::id();
        let users = Users {
            group: format!("ktg{id}"),
            daemon: format!("ktd{id}"),
            member: format!("ktm{id}"),
            outsider: format!("kto{id}"),
        };
        let ok = |args: &[&str]| {
            let (status, out, err) = run(Command::new(args[0]).args(&args[1..]));
            assert!(status.success(), "{args:?}: {out}{err}");
        };
        ok(&["groupadd", &users.group]);
        let nologin = ["-M", "-d", "/nonexistent", "-s", "/usr/sbin/nologin"];
        ok(&[&["useradd", "-g", &users.group][..], &nologin, &[&users.daemon]].concat());
        ok(&[&["useradd", "-U", "-G", &users.group][..], &nologin, &[&users.member]].concat());
        ok(&[&["useradd", "-U"][..], &nologin, &[&users.outsider]].concat());
        users
    }

    fn gid(&self) -> u32 {
        let (_, out, _) = run(Command::new("getent").args(["group", &self.group]));
        out.split(':').nth(2).and_then(|g| g.trim().parse().ok()).expect("the test group's gid")
    }
}

impl Drop for Users {
    fn drop(&mut self) {
        for user in [&self.daemon, &self.member, &self.outsider] {
            let _ = run(Command::new("userdel").arg(user));
            // A user's own group, where userdel leaves it.
            let _ = run(Command::new("groupdel").arg(user));
        }
        let _ = run(Command::new("groupdel").arg(&self.group));
    }
}

/// iceoryx2's root directory and segments of the test, removed on drop, however it ends.
struct Leftovers {
    root: PathBuf,
    shm_prefix: String,
}

impl Drop for Leftovers {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
        for entry in std::fs::read_dir("/dev/shm").into_iter().flatten().flatten() {
            if entry.file_name().to_string_lossy().starts_with(&self.shm_prefix) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
}

/// `program` as `user`, with the user's groups, in `dir` (where `config/iceoryx2.toml` is).
fn as_user(user: &str, dir: &Path, program: &Path) -> Command {
    let mut cmd = Command::new("setpriv");
    cmd.args([&format!("--reuid={user}"), &format!("--regid={}", primary_group(user)), "--init-groups", "--"]);
    cmd.arg(program).current_dir(dir).env("HOME", dir);
    cmd
}

fn primary_group(user: &str) -> String {
    let (_, out, _) = run(Command::new("id").args(["-gn", user]));
    out.trim().to_string()
}

/// Every file and directory under `dir`, with `dir`.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    out.push(dir.to_path_buf());
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() { walk(&path, out) } else { out.push(path) }
    }
}

#[test]
fn a_member_of_the_kestrel_group_subscribes_and_anybody_else_is_told_which_group_to_join() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making users needs root (CI runs as root)");
        return;
    }
    let users = Users::create();
    let gid = users.gid();
    let dir = scratch_dir("access");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).expect("chmod scratch");
    let prefix = unique_prefix("access");
    // iceoryx2's own root directory and file prefix: nothing else on the machine shares them.
    // Short: its event sockets' paths must fit a unix socket address (108 bytes).
    let root = PathBuf::from(format!("/tmp/kta{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let shm_prefix = format!("kt{}_", std::process::id());
    let _leftovers = Leftovers { root: root.clone(), shm_prefix: shm_prefix.clone() };
    std::fs::create_dir(&root).expect("root dir");
    std::os::unix::fs::chown(&root, Some(0), Some(gid)).expect("chown root dir");
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o2770)).expect("chmod root dir");
    std::fs::create_dir(dir.join("config")).expect("config dir");
    std::fs::write(
        dir.join("config/iceoryx2.toml"),
        format!("[global]\nroot-path = \"{}/\"\nprefix = \"{shm_prefix}\"\n", root.display()),
    )
    .expect("iceoryx2.toml");
    let state = dir.join("state");
    std::fs::create_dir(&state).expect("state dir");
    let (status, _, err) = run(Command::new("chown").arg(&users.daemon).arg(&state));
    assert!(status.success(), "{err}");
    let extra = format!("[estimator.standstill]\nmode = \"imu\"\n[checkpoint]\ndir = \"{}\"\n", state.display());
    let config = bus_config(&dir, &prefix, &extra);
    let kestrel = |user: &str, args: &[&str]| {
        let mut cmd = as_user(user, &dir, &bin("kestrel"));
        cmd.arg("--config").arg(&config).args(args);
        cmd
    };
    let (_c_dir, c_example) = crate::pipeline::build_c_example("print_pose");

    let mut estimator =
        Proc::spawn("estimator", as_user(&users.daemon, &dir, &bin("kestrel-estimator")).arg("--config").arg(&config));
    let echo = Proc::spawn("member's echo", &mut kestrel(&users.member, &["echo", "pose/live", "--json", "-n", "200"]));
    let c_client = Proc::spawn(
        "member's C client",
        as_user(&users.member, &dir, &c_example[0]).args(["--prefix", &prefix, "--csv", "--count", "200"]),
    );
    let ready = wait_for(Duration::from_secs(30), || {
        let (_, out, _) = run(&mut kestrel(&users.daemon, &["list", "--json"]));
        let subs = |svc: &str| listed_subscribers(&out, &format!("{prefix}/{svc}"));
        (subs("imu/raw") >= 1 && subs("pose/live") >= 2).then_some(())
    });
    assert!(
        ready.is_some(),
        "the member's consumers did not subscribe\necho: {}\nC: {}\nestimator: {}",
        echo.stderr(),
        c_client.stderr(),
        estimator.stderr()
    );

    // The outsider: refused at once, saying why and which group to join.
    for (name, mut cmd) in [
        ("outsider's echo", kestrel(&users.outsider, &["echo", "pose/live", "-n", "1"])),
        ("outsider's C client", {
            let mut c = as_user(&users.outsider, &dir, &c_example[0]);
            c.args(["--prefix", &prefix, "--count", "1"]);
            c
        }),
    ] {
        let mut refused = Proc::spawn(name, &mut cmd);
        let status = refused.wait_timeout(Duration::from_secs(20));
        // Its stderr may still be in the pipe when it has exited: the reader thread takes it.
        let _ = wait_for(Duration::from_secs(5), || refused.stderr().contains("usermod").then_some(()));
        let err = refused.stderr();
        assert!(status.is_some_and(|s| !s.success()), "{name} was not refused ({status:?}): {err}");
        assert!(
            err.contains("permission denied") && err.contains(&format!("usermod -aG {}", users.group)),
            "{name} does not say it is a permission problem and which group to join: {err}"
        );
    }

    let (status, _, err) =
        run(&mut kestrel(&users.daemon, &["pub", "imu/raw", "-n", "200", "--rate", "400", "--yaw-rate", "0.3"]));
    assert!(status.success(), "{err}");
    let poses = echo.lines_until_eof(Duration::from_secs(30));
    assert_eq!(poses.len(), 200, "member's echo: {}", echo.stderr());
    for (i, line) in poses.iter().enumerate() {
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON: {line}: {e}"));
        assert_eq!(v["imu_seq"].as_u64(), Some(i as u64), "pose {i}: {line}");
    }
    let csv = c_client.lines_until_eof(Duration::from_secs(30));
    assert_eq!(csv.len(), 200, "member's C client: {}", c_client.stderr());
    for (i, line) in csv.iter().enumerate() {
        assert_eq!(line.split(',').nth(1).and_then(|s| s.parse::<u64>().ok()), Some(i as u64), "{line}");
    }
    assert!(estimator.child.try_wait().is_ok_and(|s| s.is_none()), "the estimator died: {}", estimator.stderr());

    // Everything iceoryx2 made is the group's and nobody else's: directories setgid 2770,
    // files without any bit for others, segments in /dev/shm of the group too (the member's
    // primary group is not it).
    let mut files = Vec::new();
    walk(&root, &mut files);
    let shm: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&shm_prefix)))
        .collect();
    assert!(files.len() > 10 && shm.len() > 10, "{} files, {} segments", files.len(), shm.len());
    let member_uid = {
        let (_, out, _) = run(Command::new("id").args(["-u", &users.member]));
        out.trim().parse::<u32>().expect("uid")
    };
    assert!(shm.iter().any(|p| std::fs::metadata(p).is_ok_and(|m| m.uid() == member_uid)), "the member made none");
    for path in files.iter().chain(&shm) {
        let Ok(meta) = std::fs::metadata(path) else { continue };
        let mode = meta.mode() & 0o7777;
        assert_eq!(meta.gid(), gid, "{} has group {}, mode {mode:04o}", path.display(), meta.gid());
        assert_eq!(mode & 0o007, 0, "{} is open to others: {mode:04o}", path.display());
        if meta.is_dir() {
            assert_eq!(mode, 0o2770, "{}", path.display());
        }
    }

    // A client on stock iceoryx2 (the PyPI wheel) run as the daemons' user, as the README
    // advises, subscribes beside them (after the checks above: its own files are owner-only).
    // The venv's interpreter lives under /root (0700 here), out of the users' reach, so the
    // system Python of the same version runs with the venv's packages.
    let site = std::fs::read_dir(repo_root().join(".venv/lib"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path().join("site-packages"))
        .find(|p| p.is_dir())
        .expect("the venv's site-packages");
    let pythonpath = format!("{}:{}", site.display(), repo_root().join("tools/clients/python").display());
    let system_python = Path::new("/usr/bin/python3");
    let python = |args: &[&str]| {
        let mut cmd = as_user(&users.daemon, &dir, system_python);
        cmd.env("PYTHONPATH", &pythonpath).args(args);
        cmd
    };
    let (status, _, err) = run(&mut python(&["-c", "import iceoryx2"]));
    if status.success() {
        let example = repo_root().join("tools/clients/python/examples/print_pose.py");
        let example = example.to_str().expect("utf-8");
        // The publisher first: the client opens the topic's event service, which lives while
        // a publisher does (the estimator alone keeps only the data service).
        let mut publisher = Proc::spawn(
            "daemons' user's pub",
            &mut kestrel(&users.daemon, &["pub", "imu/raw", "-n", "100", "--rate", "400", "--wait-subscribers", "2"]),
        );
        let py = Proc::spawn(
            "daemons' user's Python",
            &mut python(&[example, "--prefix", &prefix, "--topic", "imu/raw", "--count", "100"]),
        );
        let published = publisher.wait_timeout(Duration::from_secs(30));
        assert!(published.is_some_and(|s| s.success()), "pub: {}\nPython: {}", publisher.stderr(), py.stderr());
        let lines = py.lines_until_eof(Duration::from_secs(30));
        let seqs: Vec<u64> = lines.iter().filter_map(|l| l.rsplit(' ').next()?.parse().ok()).collect();
        assert_eq!(seqs, (0..100).collect::<Vec<u64>>(), "Python as the daemons' user: {}", py.stderr());
    } else {
        println!("SKIPPED the Python part: the system Python cannot load the venv's iceoryx2: {}", err.trim());
    }

    estimator.signal(libc::SIGTERM);
    assert!(estimator.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", estimator.stderr());
    drop((echo, c_client));
    let _ = std::fs::remove_dir_all(&dir);
}
