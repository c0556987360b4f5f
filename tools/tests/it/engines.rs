//! Sweeps on the engines the README names: its Slurm job array, its shards and the
//! merge after them, and `kestrel sweep --slurm`, on a one-node Slurm the test starts
//! in a scratch directory (munge, slurmctld, slurmd), each merged summary equal to the
//! single-process sweep's byte for byte; and its Kubernetes Indexed Job, kept as a
//! file, validated against Kubernetes' schema offline.

use crate::support::{root, Scratch};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The README's fenced block that starts with `start`.
fn readme_block(start: &str) -> String {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let i = readme.find(start).unwrap_or_else(|| panic!("README has no block starting {start:?}"));
    let body = &readme[i..];
    let end = body.find("\n```").unwrap();
    body[..end + 1].to_string()
}

/// A free TCP port on loopback (closed again at once; the daemons bind it next).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A one-node Slurm of our own: its daemons are children of the test, ended by their
/// pids on drop; its state, spool, logs and munge socket in `dir`.
struct OneNodeSlurm {
    conf: PathBuf,
    daemons: Vec<Child>,
}

impl OneNodeSlurm {
    fn start(dir: &Path) -> Self {
        for d in ["state", "spool"] {
            std::fs::create_dir(dir.join(d)).unwrap();
        }
        let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout).unwrap().trim().to_string();
        let p = |n: &str| dir.join(n).display().to_string();
        let mut daemons = Vec::new();
        // munged as root needs --force; in the foreground it stays our child.
        daemons.push(
            Command::new("munged")
                .args(["--force", "--foreground", "--key-file=/etc/munge/munge.key"])
                .arg(format!("--socket={}", p("munge.sock")))
                .arg(format!("--pid-file={}", p("munged.pid")))
                .arg(format!("--log-file={}", p("munged.log")))
                .arg(format!("--seed-file={}", p("munged.seed")))
                .stderr(Stdio::null())
                .spawn()
                .expect("munged (tools/scripts/install-deps.sh installs it)"),
        );
        let t = Instant::now();
        while !dir.join("munge.sock").exists() {
            assert!(t.elapsed() < Duration::from_secs(10), "munged made no socket");
            std::thread::sleep(Duration::from_millis(20));
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=kestrel\nSlurmctldHost={host}\nSlurmctldPort={}\nSlurmdPort={}\n\
                 SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\n\
                 StateSaveLocation={}\nSlurmdSpoolDir={}\nSlurmctldPidFile={}\nSlurmdPidFile={}\n\
                 SlurmctldLogFile={}\nSlurmdLogFile={}\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\nMpiDefault=none\n\
                 SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\nReturnToService=2\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
                 PartitionName=kestrel Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                free_port(),
                free_port(),
                p("munge.sock"),
                p("state"),
                p("spool"),
                p("slurmctld.pid"),
                p("slurmd.pid"),
                p("slurmctld.log"),
                p("slurmd.log"),
            ),
        )
        .unwrap();
        for d in ["slurmctld", "slurmd"] {
            daemons.push(Command::new(d).arg("-D").arg("-f").arg(&conf).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap());
        }
        let me = OneNodeSlurm { conf, daemons };
        let t = Instant::now();
        loop {
            let o = me.cmd("sinfo").args(["-h", "-o", "%T"]).output().unwrap();
            if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
                return me;
            }
            assert!(t.elapsed() < Duration::from_secs(30), "the node never went idle: {}", String::from_utf8_lossy(&o.stderr));
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// A Slurm client command on this cluster, with the built kestrel on its PATH.
    fn cmd(&self, program: &str) -> Command {
        let bin = Path::new(env!("CARGO_BIN_EXE_kestrel")).parent().unwrap().to_path_buf();
        let path = std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default())))
            .unwrap();
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf).env("PATH", path);
        c
    }

    /// Until no job is left in the queue.
    fn drain(&self, within: Duration) {
        let t = Instant::now();
        loop {
            let o = self.cmd("squeue").args(["-h", "-o", "%i %T"]).output().unwrap();
            let q = String::from_utf8_lossy(&o.stdout).to_string();
            if o.status.success() && q.trim().is_empty() {
                return;
            }
            assert!(t.elapsed() < within, "jobs still queued: {q}");
            std::thread::sleep(Duration::from_millis(250));
        }
    }
}

impl Drop for OneNodeSlurm {
    fn drop(&mut self) {
        for d in self.daemons.iter_mut().rev() {
            crate::support::signal(d.id() as i32, libc::SIGTERM);
            let t = Instant::now();
            while d.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}

fn sbatch_id(o: std::process::Output) -> String {
    assert!(o.status.success(), "sbatch: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap().to_string()
}

const RUNS: &str = "8";
const SHARDS: u64 = 4;

#[test]
fn the_readmes_slurm_array_and_sweep_slurm_merge_to_the_single_sweep_byte_for_byte() {
    if !crate::support::is_root() {
        eprintln!("skipped: starting slurmctld, slurmd and munged needs root");
        return;
    }
    let _flights = crate::support::shared();
    let dir = Scratch::new("slurm");
    let slurm = OneNodeSlurm::start(&dir.0);
    // The jobs run where the README's do: a directory with the repository's config/.
    let work = dir.0.join("work");
    std::fs::create_dir(&work).unwrap();
    std::os::unix::fs::symlink(root().join("config"), work.join("config")).unwrap();

    // The README's array, as written but for its size: 4 shards of 8 runs, 1 CPU each.
    let script = readme_block("#!/bin/bash\n#SBATCH --job-name=kestrel-sweep");
    for from in ["--array=0-9", "--cpus-per-task=8", "--runs 10000"] {
        assert!(script.contains(from), "the README's script has {from}: {script}");
    }
    let script = script.replace("--array=0-9", "--array=0-3").replace("--cpus-per-task=8", "--cpus-per-task=1").replace("--runs 10000", &format!("--runs {RUNS}"));
    std::fs::write(work.join("array.sh"), &script).unwrap();
    let array = sbatch_id(slurm.cmd("sbatch").current_dir(&work).args(["--parsable", "array.sh"]).output().unwrap());
    // The README's merge, after the array (`--wait`: until it has run).
    let merge = slurm
        .cmd("sbatch")
        .current_dir(&work)
        .args(["--parsable", "--wait", "--kill-on-invalid-dep=yes", &format!("--dependency=afterok:{array}"), "--wrap"])
        .arg("kestrel sweep merge results/shard-* --out results/all")
        .output()
        .unwrap();
    let merged = std::fs::read(work.join("results/all/summary.json"))
        .unwrap_or_else(|e| panic!("the merge wrote no summary ({e}): {}", String::from_utf8_lossy(&merge.stderr)));
    for i in 0..SHARDS {
        assert!(work.join(format!("results/shard-{i}/sweep.json")).exists(), "shard {i} ran");
    }

    // The same sweep in one process.
    let single = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .current_dir(&work)
        .args(["sweep", "config/case1.toml", "--runs", RUNS, "--perturb", "config/sweeps/real_world.toml", "--out", "single"])
        .output()
        .unwrap();
    assert!(single.status.success(), "{}", String::from_utf8_lossy(&single.stderr));
    let single = std::fs::read(work.join("single/summary.json")).unwrap();
    assert!(merged == single, "the README's array merged differs from the single sweep");

    // `kestrel sweep --slurm`: the same array and merge, written and submitted for us.
    let o = slurm
        .cmd("kestrel")
        .current_dir(&work)
        .args(["sweep", "config/case1.toml", "--runs", RUNS, "--perturb", "config/sweeps/real_world.toml"])
        .args(["--slurm", &SHARDS.to_string(), "--out", "via-slurm"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains(&format!("submitted the sweep's {SHARDS} shards as job array")), "{text}");
    slurm.drain(Duration::from_secs(120));
    let via = std::fs::read(work.join("via-slurm/all/summary.json")).unwrap_or_else(|e| {
        let log = std::fs::read_to_string(work.join("via-slurm/slurm/merge.out")).unwrap_or_default();
        panic!("sweep --slurm merged nothing ({e}): {log}")
    });
    assert!(via == single, "sweep --slurm merged differs from the single sweep");
}

#[test]
fn the_readmes_kubernetes_job_is_the_kept_manifest_and_valid_against_the_schema() {
    let file = root().join("tools/deploy/kubernetes/sweep-job.yaml");
    let kept = std::fs::read_to_string(&file).unwrap();
    assert_eq!(readme_block("apiVersion: batch/v1\nkind: Job"), kept, "README's Job and {} differ", file.display());
    let validate = |f: &Path| Command::new("kubernetes-validate").arg("--strict").arg(f).output().expect("kubernetes-validate (install-deps.sh)");
    let o = validate(&file);
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    // The validator does reject a manifest Kubernetes would: a misspelt field.
    let dir = Scratch::new("k8s");
    let bad = dir.0.join("bad.yaml");
    std::fs::write(&bad, kept.replace("parallelism:", "paralelism:")).unwrap();
    let o = validate(&bad);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stdout).contains("'paralelism' was unexpected"), "{o:?}");
}
