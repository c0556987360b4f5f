//! CPU lists as the kernel writes and reads them: `0-3,5` (cpulist, e.g.
//! `/sys/devices/system/cpu/online`, `smp_affinity_list`, `isolcpus=`), and the hex
//! masks of `/proc/irq/*/smp_affinity` (`ff,00000003`).

use std::collections::BTreeSet;

/// A set of CPU indices.
pub type CpuSet = BTreeSet<usize>;

/// What the doctor could not read or parse.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DoctorError {
    /// A file of the kernel's view would not read.
    Read { path: String, error: String },
    /// An item of a cpulist is no CPU and no range.
    CpuList { part: String, list: String },
    /// A leading item of `isolcpus=` is no flag the kernel knows.
    IsolcpusFlag { flag: String, value: String },
    IsolcpusNoCpu { value: String },
    CpuMask { mask: String },
    /// A kernel setting that should be a number.
    NotANumber { name: &'static str, value: String },
}

impl core::fmt::Display for DoctorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DoctorError::Read { path, error } => write!(f, "cannot read {path}: {error}"),
            DoctorError::CpuList { part, list } => write!(f, "`{part}` in CPU list `{list}` is not a CPU or a range a-b"),
            DoctorError::IsolcpusFlag { flag, value } => write!(f, "`{flag}` in isolcpus={value} is not a flag the kernel knows (domain, nohz, managed_irq)"),
            DoctorError::IsolcpusNoCpu { value } => write!(f, "isolcpus={value} names no CPU"),
            DoctorError::CpuMask { mask } => write!(f, "`{mask}` is not a hex CPU mask"),
            DoctorError::NotANumber { name, value } => write!(f, "{name} = `{value}` is not a number"),
        }
    }
}

impl std::error::Error for DoctorError {}

/// Parses a cpulist: comma-separated CPUs and ranges `a-b`, also the kernel's strided
/// form `a-b:used/group` (of each group of `group` CPUs from `a`, the first `used`).
/// Whitespace around the whole list is ignored; an empty list is the empty set.
pub fn parse_cpu_list(s: &str) -> Result<CpuSet, DoctorError> {
    let s = s.trim();
    let mut set = CpuSet::new();
    if s.is_empty() {
        return Ok(set);
    }
    for part in s.split(',') {
        let bad = || DoctorError::CpuList { part: part.to_string(), list: s.to_string() };
        let (range, stride) = match part.split_once(':') {
            Some((r, st)) => {
                let (used, group) = st.split_once('/').ok_or_else(bad)?;
                let used: usize = used.parse().map_err(|_| bad())?;
                let group: usize = group.parse().map_err(|_| bad())?;
                if used == 0 || group == 0 || used > group {
                    return Err(bad());
                }
                (r, Some((used, group)))
            }
            None => (part, None),
        };
        let (lo, hi) = match range.split_once('-') {
            Some((a, b)) => (a.parse::<usize>().map_err(|_| bad())?, b.parse::<usize>().map_err(|_| bad())?),
            None => {
                let c = range.parse::<usize>().map_err(|_| bad())?;
                (c, c)
            }
        };
        if lo > hi {
            return Err(bad());
        }
        for c in lo..=hi {
            if stride.is_none_or(|(used, group)| (c - lo) % group < used) {
                set.insert(c);
            }
        }
    }
    Ok(set)
}

/// The kernel's form of a set: ascending, consecutive runs as `a-b` (`2-3,5`);
/// `(none)` for the empty set.
pub fn format_cpu_list(set: &CpuSet) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut it = set.iter().copied().peekable();
    while let Some(lo) = it.next() {
        let mut hi = lo;
        while it.peek() == Some(&(hi + 1)) {
            hi = it.next().unwrap_or(hi);
        }
        out.push(if lo == hi { lo.to_string() } else { format!("{lo}-{hi}") });
    }
    if out.is_empty() {
        "(none)".into()
    } else {
        out.join(",")
    }
}

/// What `isolcpus=` says: its flags (`domain`, `nohz`, `managed_irq`) and its CPUs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Isolcpus {
    /// The flags before the CPU list, in order.
    pub flags: Vec<String>,
    /// The CPUs named.
    pub cpus: CpuSet,
}

impl Isolcpus {
    /// Whether the CPUs leave the scheduler's load balancing: `domain` is the
    /// kernel's default when no flag is given, and must be named when flags are.
    pub fn isolates_domain(&self) -> bool {
        self.flags.is_empty() || self.flags.iter().any(|f| f == "domain")
    }
}

/// The flags `isolcpus=` takes (Documentation/admin-guide/kernel-parameters.txt).
const ISOLCPUS_FLAGS: [&str; 3] = ["domain", "nohz", "managed_irq"];

/// Parses the value of `isolcpus=`: `[flag,...,]cpulist`, e.g. `managed_irq,domain,2-3`.
/// A flag is a leading comma-separated item that starts with a letter.
pub fn parse_isolcpus(s: &str) -> Result<Isolcpus, DoctorError> {
    let items: Vec<&str> = s.trim().split(',').collect();
    let n_flags = items.iter().take_while(|i| i.starts_with(|c: char| c.is_ascii_alphabetic())).count();
    let flags: Vec<String> = items[..n_flags].iter().map(|f| f.to_string()).collect();
    if let Some(f) = flags.iter().find(|f| !ISOLCPUS_FLAGS.contains(&f.as_str())) {
        return Err(DoctorError::IsolcpusFlag { flag: f.clone(), value: s.trim().to_string() });
    }
    let cpus = parse_cpu_list(&items[n_flags..].join(","))?;
    if cpus.is_empty() {
        return Err(DoctorError::IsolcpusNoCpu { value: s.trim().to_string() });
    }
    Ok(Isolcpus { flags, cpus })
}

/// Parses a hex CPU mask as in `/proc/irq/default_smp_affinity`: 32-bit words,
/// most significant first, separated by commas (`ff,00000003`).
pub fn parse_cpu_mask(s: &str) -> Result<CpuSet, DoctorError> {
    let s = s.trim();
    let bad = || DoctorError::CpuMask { mask: s.to_string() };
    if s.is_empty() {
        return Err(bad());
    }
    let mut set = CpuSet::new();
    for (word_index, word) in s.rsplit(',').enumerate() {
        let w = u32::from_str_radix(word, 16).map_err(|_| bad())?;
        for bit in 0..32 {
            if w & (1 << bit) != 0 {
                set.insert(word_index * 32 + bit);
            }
        }
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &[usize]) -> CpuSet {
        v.iter().copied().collect()
    }

    #[test]
    fn cpu_lists_parse_singles_ranges_and_strides() {
        assert_eq!(parse_cpu_list("2-3,5").unwrap(), set(&[2, 3, 5]));
        assert_eq!(parse_cpu_list("0").unwrap(), set(&[0]));
        assert_eq!(parse_cpu_list(" 0-1\n").unwrap(), set(&[0, 1]));
        assert_eq!(parse_cpu_list("").unwrap(), set(&[]));
        // The kernel's example: 0-1023:2/256 is 0,1,256,257,512,513,768,769.
        assert_eq!(parse_cpu_list("0-1023:2/256").unwrap(), set(&[0, 1, 256, 257, 512, 513, 768, 769]));
        for bad in ["a", "3-1", "1-", "1,,2", "0-7:3/2", "0-7:0/2"] {
            assert!(parse_cpu_list(bad).is_err(), "{bad} must not parse");
        }
    }

    #[test]
    fn cpu_lists_format_as_the_kernel_does() {
        assert_eq!(format_cpu_list(&set(&[2, 3, 5])), "2-3,5");
        assert_eq!(format_cpu_list(&set(&[0, 2, 4, 5, 6])), "0,2,4-6");
        assert_eq!(format_cpu_list(&set(&[])), "(none)");
    }

    #[test]
    fn isolcpus_flags_are_split_from_the_list() {
        let i = parse_isolcpus("managed_irq,domain,2-3").unwrap();
        assert_eq!(i.flags, ["managed_irq", "domain"]);
        assert_eq!(i.cpus, set(&[2, 3]));
        assert!(i.isolates_domain());
        let plain = parse_isolcpus("2,3").unwrap();
        assert!(plain.flags.is_empty() && plain.isolates_domain());
        assert_eq!(plain.cpus, set(&[2, 3]));
        // Flags without `domain`: the CPUs stay in the load balancer.
        assert!(!parse_isolcpus("nohz,managed_irq,1").unwrap().isolates_domain());
        assert!(parse_isolcpus("domain,x-1").is_err());
        assert!(parse_isolcpus("domain").is_err());
        assert!(parse_isolcpus("").is_err());
    }

    #[test]
    fn hex_masks_parse_word_by_word() {
        assert_eq!(parse_cpu_mask("3").unwrap(), set(&[0, 1]));
        assert_eq!(parse_cpu_mask("0c\n").unwrap(), set(&[2, 3]));
        assert_eq!(parse_cpu_mask("1,00000001").unwrap(), set(&[0, 32]));
        assert!(parse_cpu_mask("xyz").is_err());
        assert!(parse_cpu_mask("").is_err());
    }
}
