//! A structure-aware, outcome-guided fuzzer for the `.vox` loader and scene building, on stable
//! Rust (no sanitizer runtime needed).
//!
//! ```sh
//! cargo run --release -p svo-scene --example fuzz -- --execs 1000000 --jobs 2 \
//!     --seeds ../shared/vox --seeds crates/svo-scene/tests/data/fuzz --findings fuzz-findings
//! ```
//!
//! The supervisor starts `--jobs` workers (this program with `--worker`), each under
//! `prlimit --as` (a hard address-space limit per worker, `--memory`, so an allocation that
//! escapes the loader's budget aborts the worker instead of passing unnoticed) and each with its
//! own random seed. A worker parses mutated files with `parse_vox_with` inside `catch_unwind`,
//! within a memory budget of an eighth of that limit, and writes each input to `current-N.vox`
//! (one positioned write) before parsing it, so when a worker dies (abort, stack overflow, a
//! signal) or stops reporting for `--hang` seconds (killed), the supervisor keeps that input
//! as a finding and starts the worker again. Panics and inputs slower than `--slow` seconds are
//! findings too. Every finding belongs in the regression corpus the test suite runs
//! (`crates/svo-scene/tests/data/fuzz/`). The run exits with status 1 when it found anything.
//!
//! Mutations know the format: chunks are parsed out of MAIN and mutated as chunks (delete,
//! duplicate, swap, splice from another seed, nest inside another, corrupt a size field), u32
//! fields set to boundary values, dictionary values replaced by extreme numbers, scene-graph
//! edges rewired, plus plain bit flips, byte insertions and truncation. Guidance: an input whose
//! outcome (the error message with its numbers removed, or for a scene its voxel and instance
//! counts in powers of two) has not been seen before joins the corpus.

use std::collections::HashSet;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use svo_scene::Budget;

struct Args {
    execs: u64,
    jobs: u32,
    seeds: Vec<PathBuf>,
    findings: PathBuf,
    memory: u64,
    slow: f64,
    hang: u64,
    worker: Option<u32>,
    seed: u64,
}

fn parse_args() -> Args {
    let mut a = Args {
        execs: 100_000,
        jobs: 2,
        seeds: Vec::new(),
        findings: PathBuf::from("fuzz-findings"),
        memory: 1 << 30,
        slow: 2.0,
        hang: 60,
        worker: None,
        seed: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--execs" => a.execs = value().parse().expect("--execs N"),
            "--jobs" => a.jobs = value().parse().expect("--jobs N"),
            "--seeds" => a.seeds.push(value().into()),
            "--findings" => a.findings = value().into(),
            "--memory" => a.memory = Budget::parse(&value()).expect("--memory SIZE").bytes,
            "--slow" => a.slow = value().parse().expect("--slow SECONDS"),
            "--hang" => a.hang = value().parse().expect("--hang SECONDS"),
            "--worker" => a.worker = Some(value().parse().expect("--worker N")),
            "--seed" => a.seed = value().parse().expect("--seed N"),
            _ => panic!("unknown flag {flag}"),
        }
    }
    a
}

fn main() {
    let args = parse_args();
    std::fs::create_dir_all(&args.findings).expect("create the findings directory");
    match args.worker {
        Some(n) => worker(&args, n),
        None => supervise(&args),
    }
}

/// Starts the workers, restarts the ones that die, keeps what killed them.
fn supervise(args: &Args) {
    let start = Instant::now();
    let per_job = args.execs.div_ceil(u64::from(args.jobs));
    let exe = std::env::current_exe().expect("own path");
    let prlimit = Command::new("prlimit").arg("--version").output().is_ok_and(|o| o.status.success());
    if !prlimit {
        eprintln!("prlimit not found: workers run without an address-space limit");
    }
    let handles: Vec<_> = (0..args.jobs)
        .map(|job| {
            let (exe, args_seeds, findings) = (exe.clone(), args.seeds.clone(), args.findings.clone());
            let (memory, slow, hang, seed) = (args.memory, args.slow, args.hang, args.seed);
            std::thread::spawn(move || {
                let mut done = 0u64;
                let mut deaths = 0u32;
                let mut restart = 0u64;
                let mut outcomes = 0u64;
                while done < per_job {
                    let mut cmd = if prlimit {
                        let mut c = Command::new("prlimit");
                        c.arg(format!("--as={memory}")).arg("--").arg(&exe);
                        c
                    } else {
                        Command::new(&exe)
                    };
                    cmd.args(["--worker", &job.to_string(), "--execs", &(per_job - done).to_string()]);
                    cmd.args(["--seed", &(seed * 1000 + u64::from(job) * 100 + restart).to_string()]);
                    cmd.args(["--memory", &memory.to_string(), "--slow", &slow.to_string()]);
                    cmd.arg("--findings").arg(&findings);
                    for s in &args_seeds {
                        cmd.arg("--seeds").arg(s);
                    }
                    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("start a worker");
                    let out = child.stdout.take().unwrap();
                    let (tx, rx) = std::sync::mpsc::channel::<String>();
                    std::thread::spawn(move || {
                        for line in BufReader::new(out).lines().map_while(Result::ok) {
                            if tx.send(line).is_err() {
                                break;
                            }
                        }
                    });
                    let mut ran = 0u64;
                    let hung = loop {
                        match rx.recv_timeout(Duration::from_secs(hang)) {
                            Ok(line) => {
                                if let Some(n) = line.strip_prefix("execs ") {
                                    if job == 0 && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
                                        eprint!("\rworker 0: execs, outcomes, slowest s: {n} ");
                                    }
                                    let mut parts = n.split(' ');
                                    ran = parts.next().and_then(|v| v.parse().ok()).unwrap_or(ran);
                                    outcomes = parts.next().and_then(|v| v.parse().ok()).unwrap_or(outcomes);
                                }
                            }
                            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => break true,
                            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break false,
                        }
                    };
                    if hung {
                        let _ = child.kill();
                    }
                    let status = child.wait().expect("wait for a worker");
                    done += ran;
                    if hung || !status.success() {
                        deaths += 1;
                        let what = if hung { "hang".to_string() } else { format!("death-{status}") };
                        let current = findings.join(format!("current-{job}.vox"));
                        let what: String =
                            what.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
                        let kept = findings.join(format!("{what}-job{job}-{restart}.vox"));
                        let _ = std::fs::copy(&current, &kept);
                        eprintln!("worker {job}: {what} after {ran} execs; input kept as {}", kept.display());
                        done += 1;
                    }
                    restart += 1;
                }
                (done, deaths, outcomes)
            })
        })
        .collect();
    let mut total = 0;
    let mut deaths = 0;
    for (job, h) in handles.into_iter().enumerate() {
        let (d, k, o) = h.join().unwrap();
        println!("worker {job}: {d} execs, {o} distinct outcomes, {k} deaths or hangs");
        total += d;
        deaths += k;
    }
    let secs = start.elapsed().as_secs_f64();
    let kept: Vec<_> = std::fs::read_dir(&args.findings)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| !n.starts_with("current-"))
                .collect()
        })
        .unwrap_or_default();
    println!(
        "{total} execs in {secs:.0} s ({:.0}/s), {deaths} deaths or hangs; findings in {}: {kept:?}",
        total as f64 / secs,
        args.findings.display()
    );
    if deaths > 0 || !kept.is_empty() {
        // A finding fails the run (CI runs a short one).
        std::process::exit(1);
    }
}

/// xorshift64*.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn chance(&mut self, one_in: u64) -> bool {
        self.next().is_multiple_of(one_in)
    }
}

/// A chunk: id, content, children bytes.
#[derive(Clone)]
struct Chunk {
    id: [u8; 4],
    content: Vec<u8>,
    children: Vec<u8>,
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at + 4).map(|s| u32::from_le_bytes(s.try_into().unwrap()))
}

/// MAIN's children, as far as they parse.
fn chunks_of(bytes: &[u8]) -> Vec<Chunk> {
    let mut out = Vec::new();
    let mut at = 20;
    while let (Some(n), Some(m)) = (u32_at(bytes, at + 4), u32_at(bytes, at + 8)) {
        let (n, m) = (n as usize, m as usize);
        let Some(end) = (at + 12).checked_add(n).and_then(|e| e.checked_add(m)).filter(|&e| e <= bytes.len()) else {
            break;
        };
        out.push(Chunk {
            id: bytes[at..at + 4].try_into().unwrap(),
            content: bytes[at + 12..at + 12 + n].to_vec(),
            children: bytes[at + 12 + n..end].to_vec(),
        });
        at = end;
    }
    out
}

fn serialize(chunk: &Chunk, out: &mut Vec<u8>) {
    out.extend_from_slice(&chunk.id);
    out.extend_from_slice(&(chunk.content.len() as u32).to_le_bytes());
    out.extend_from_slice(&(chunk.children.len() as u32).to_le_bytes());
    out.extend_from_slice(&chunk.content);
    out.extend_from_slice(&chunk.children);
}

fn file_of(chunks: &[Chunk]) -> Vec<u8> {
    let mut body = Vec::new();
    for c in chunks {
        serialize(c, &mut body);
    }
    let mut out = b"VOX \x96\0\0\0MAIN\0\0\0\0".to_vec();
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend(body);
    out
}

/// Largest seed or corpus entry: larger files (hundreds of thousands of voxels) cost
/// milliseconds per parse and add little the small ones do not reach.
const MAX_SEED: usize = 64 << 10;

const INTERESTING: [u32; 14] =
    [0, 1, 2, 7, 8, 255, 256, 257, 0x7fff, 0xffff, 0x7fff_ffff, 0x8000_0000, 0xffff_fffe, 0xffff_ffff];
const NUMBERS: [&str; 10] =
    ["2147483647", "-2147483648", "4294967295", "0", "-1", "1e40", "nan", "99999999999", "255", "-0"];

fn mutate(input: &[u8], corpus: &[Vec<u8>], rng: &mut Rng) -> Vec<u8> {
    let mut chunks = chunks_of(input);
    let rounds = 1 + rng.below(4);
    let mut raw: Option<Vec<u8>> = None;
    for _ in 0..rounds {
        let k = chunks.len();
        match rng.below(14) {
            0 if k > 0 => {
                chunks.remove(rng.below(k));
            }
            1 if k > 0 => {
                let c = chunks[rng.below(k)].clone();
                let at = rng.below(k + 1);
                let most = if rng.chance(4) { 64 } else { 2 };
                for _ in 0..1 + rng.below(most) {
                    chunks.insert(at, c.clone());
                }
            }
            2 if k > 1 => {
                let (a, b) = (rng.below(k), rng.below(k));
                chunks.swap(a, b);
            }
            3 if !corpus.is_empty() => {
                let other = chunks_of(&corpus[rng.below(corpus.len())]);
                if !other.is_empty() {
                    let c = other[rng.below(other.len())].clone();
                    chunks.insert(rng.below(k + 1), c);
                }
            }
            4 if k > 0 => {
                // Nest: one chunk into another's children, a few levels deep or very deep
                // (headers written outside in: each level's children are the levels below).
                let c = chunks.remove(rng.below(k));
                let mut inner = Vec::new();
                serialize(&c, &mut inner);
                let most = if rng.chance(16) { 20_000 } else { 3 };
                let levels = rng.below(most);
                let mut bytes = Vec::with_capacity(12 * levels + inner.len());
                for level in (0..levels).rev() {
                    bytes.extend_from_slice(b"NEST\0\0\0\0");
                    bytes.extend_from_slice(&((inner.len() + 12 * level) as u32).to_le_bytes());
                }
                bytes.extend(inner);
                if let Some(host) = chunks.get_mut(rng.below(k.saturating_sub(1))) {
                    host.children.extend(bytes);
                }
            }
            5..=7 if k > 0 => {
                // A u32 field to a boundary value.
                let c = &mut chunks[rng.below(k)];
                if c.content.len() >= 4 {
                    let at = rng.below(c.content.len() / 4) * 4;
                    let v = if rng.chance(3) { rng.next() as u32 } else { INTERESTING[rng.below(INTERESTING.len())] };
                    c.content[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            8 if k > 0 => {
                // A dictionary value (a string of digits) to an extreme number.
                let c = &mut chunks[rng.below(k)];
                let text = String::from_utf8_lossy(&c.content).into_owned();
                if let Some(pos) = text.find(|ch: char| ch.is_ascii_digit() || ch == '-') {
                    let end = text[pos..]
                        .find(|ch: char| !(ch.is_ascii_digit() || ch == '-'))
                        .map_or(text.len(), |e| pos + e);
                    if end <= c.content.len() && pos >= 4 {
                        let n = NUMBERS[rng.below(NUMBERS.len())].as_bytes();
                        let mut content = c.content[..pos].to_vec();
                        content.extend_from_slice(n);
                        content.extend_from_slice(&c.content[end..]);
                        // Fix the string's length prefix when it sits right before.
                        let old_len = u32_at(&c.content, pos - 4).unwrap_or(0) as usize;
                        if old_len == end - pos {
                            content[pos - 4..pos].copy_from_slice(&(n.len() as u32).to_le_bytes());
                        }
                        c.content = content;
                    }
                }
            }
            9 if k > 0 => {
                // Scene-graph edges: a group's or transform's child ids rewired.
                let c = &mut chunks[rng.below(k)];
                if (&c.id == b"nGRP" || &c.id == b"nTRN") && c.content.len() >= 8 {
                    let at = 4 + rng.below((c.content.len() - 4) / 4) * 4;
                    let v = rng.below(8) as u32;
                    c.content[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            10 => {
                let mut b = raw.take().unwrap_or_else(|| file_of(&chunks));
                if !b.is_empty() {
                    for _ in 0..1 + rng.below(8) {
                        let at = rng.below(b.len());
                        b[at] ^= 1 << rng.below(8);
                    }
                }
                raw = Some(b);
            }
            11 => {
                let mut b = raw.take().unwrap_or_else(|| file_of(&chunks));
                let at = rng.below(b.len() + 1);
                b.truncate(at);
                raw = Some(b);
            }
            12 => {
                let mut b = raw.take().unwrap_or_else(|| file_of(&chunks));
                let at = rng.below(b.len() + 1);
                let junk: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next() as u8).collect();
                b.splice(at..at, junk);
                raw = Some(b);
            }
            _ if k > 0 => {
                // A chunk header's size fields lie.
                let mut b = file_of(&chunks);
                let c = rng.below(k);
                let at = 20 + chunks[..c].iter().map(|c| 12 + c.content.len() + c.children.len()).sum::<usize>();
                let field = at + 4 + 4 * rng.below(2);
                let v = INTERESTING[rng.below(INTERESTING.len())];
                b[field..field + 4].copy_from_slice(&v.to_le_bytes());
                raw = Some(b);
            }
            _ => {}
        }
        if raw.is_some() {
            break;
        }
    }
    raw.unwrap_or_else(|| file_of(&chunks))
}

/// What an outcome looks like without its numbers: new shapes of outcome steer the corpus.
fn outcome(r: &Result<svo_scene::Scene, svo_scene::SceneError>) -> String {
    match r {
        Ok(s) => format!(
            "ok v{} e{} m{}",
            64 - s.octree.voxel_count().leading_zeros(),
            32 - s.extent.max_element().leading_zeros(),
            s.materials.len()
        ),
        Err(e) => e.to_string().chars().filter(|c| !c.is_ascii_digit()).collect(),
    }
}

fn load_seeds(paths: &[PathBuf]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut visit = |p: &Path| {
        if let Ok(b) = std::fs::read(p)
            && b.len() <= MAX_SEED
        {
            out.push(b);
        }
    };
    for p in paths {
        if p.is_dir() {
            let mut stack = vec![p.clone()];
            while let Some(d) = stack.pop() {
                for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                    let q = e.path();
                    if q.is_dir() {
                        stack.push(q);
                    } else if q.extension().is_some_and(|x| x == "vox") {
                        visit(&q);
                    }
                }
            }
        } else {
            visit(p);
        }
    }
    // A minimal scene-graph file, so there is always something to grow from.
    let m = |id: &[u8; 4], c: Vec<u8>| Chunk { id: *id, content: c, children: Vec::new() };
    let u = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    out.push(file_of(&[
        m(b"SIZE", u(&[2, 2, 2])),
        m(b"XYZI", [u(&[2]), vec![0, 0, 0, 1, 1, 1, 1, 2]].concat()),
        m(b"nTRN", [u(&[0, 0, 1, u32::MAX, 0, 1, 1, 2]), b"_t".to_vec(), u(&[5]), b"1 2 3".to_vec()].concat()),
        m(b"nGRP", u(&[1, 0, 2, 2, 2])),
        m(b"nTRN", u(&[2, 0, 3, u32::MAX, 0, 1, 0])),
        m(b"nSHP", u(&[3, 0, 1, 0, 0])),
    ]));
    out
}

fn worker(args: &Args, job: u32) {
    let mut corpus = load_seeds(&args.seeds);
    let seeds = corpus.len();
    let mut rng = Rng(args.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let budget = Budget::bytes(args.memory / 8);
    let current = std::fs::File::create(args.findings.join(format!("current-{job}.vox"))).expect("current input file");
    let mut seen: HashSet<String> = HashSet::new();
    std::panic::set_hook(Box::new(|_| {}));
    let stdout = std::io::stdout();
    let mut slowest = 0.0f64;
    for i in 0..args.execs {
        let base = &corpus[rng.below(corpus.len())];
        let input = if i < seeds as u64 { base.clone() } else { mutate(base, &corpus, &mut rng) };
        current.set_len(input.len() as u64).unwrap();
        current.write_all_at(&input, 0).unwrap();
        let t = Instant::now();
        let r = std::panic::catch_unwind(|| svo_scene::vox::parse_vox_with(&input, "fuzz.vox", &budget));
        let secs = t.elapsed().as_secs_f64();
        slowest = slowest.max(secs);
        let name = match &r {
            Err(_) => Some("panic"),
            Ok(_) if secs > args.slow => Some("slow"),
            _ => None,
        };
        if let Some(what) = name {
            let path = args.findings.join(format!("{what}-job{job}-{i}.vox"));
            std::fs::write(&path, &input).unwrap();
        }
        if let Ok(r) = &r
            && seen.insert(outcome(r))
            && corpus.len() < 20_000
            && input.len() <= MAX_SEED
        {
            corpus.push(input);
        }
        if (i + 1) % 2000 == 0 || i + 1 == args.execs {
            let mut out = stdout.lock();
            let _ = writeln!(out, "execs {} {} {slowest:.3}", i + 1, seen.len());
            let _ = out.flush();
        }
    }
}
