//! The board's instruction gate: the PC/104 board's Cyrix GX1 is a Pentium-class CPU
//! with MMX and without the P6 additions, so the `untether` binary must contain no
//! instruction it lacks. We read `objdump -d` of the binary and refuse:
//! - CMOVcc, FCMOVcc, FCOMI/FCOMIP/FUCOMI/FUCOMIP (P6);
//! - the multi-byte NOP `0F 1F` (`nopl`/`nopw`, P6), which assemblers use as padding;
//! - SSE and later: any `%xmm`/`%ymm`/`%zmm` operand, and the SSE instructions that
//!   take none (MXCSR access, fences, non-temporal stores and prefetches, CLFLUSH).

/// Why an instruction is not allowed on the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Forbidden {
    /// A P6 conditional move or x87 compare-to-flags.
    P6,
    /// The P6 multi-byte NOP.
    LongNop,
    /// SSE or later.
    Sse,
}

/// One refused instruction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Finding {
    /// Why.
    pub class: Forbidden,
    /// The function it is in, as objdump names it.
    pub symbol: String,
    /// The disassembly line.
    pub line: String,
}

const P6_EXACT: [&str; 4] = ["fcomi", "fcomip", "fucomi", "fucomip"];
const SSE_EXACT: [&str; 11] = [
    "ldmxcsr",
    "stmxcsr",
    "sfence",
    "lfence",
    "mfence",
    "prefetchnta",
    "prefetcht0",
    "prefetcht1",
    "prefetcht2",
    "movnti",
    "clflush",
];

/// Classifies one instruction (`mnemonic operands`), if it is forbidden.
pub fn classify(instruction: &str) -> Option<Forbidden> {
    let mut parts = instruction.split_whitespace();
    let mnemonic = parts.next()?;
    // Prefixes such as `lock` or `rep` stand before the real mnemonic.
    let mnemonic = match mnemonic {
        "lock" | "rep" | "repz" | "repnz" | "repe" | "repne" | "data16" | "cs" | "ds" => {
            parts.next().unwrap_or(mnemonic)
        }
        m => m,
    };
    let operands: String = parts.collect::<Vec<_>>().join(" ");
    if mnemonic.starts_with("cmov") || mnemonic.starts_with("fcmov") || P6_EXACT.contains(&mnemonic)
    {
        return Some(Forbidden::P6);
    }
    if mnemonic == "nopl" || mnemonic == "nopw" {
        return Some(Forbidden::LongNop);
    }
    if SSE_EXACT.contains(&mnemonic)
        || ["%xmm", "%ymm", "%zmm"]
            .iter()
            .any(|r| operands.contains(r))
    {
        return Some(Forbidden::Sse);
    }
    None
}

/// Scans `objdump -d --no-show-raw-insn` output.
pub fn scan(disassembly: &str) -> (usize, Vec<Finding>) {
    let mut symbol = String::new();
    let mut instructions = 0;
    let mut findings = Vec::new();
    for line in disassembly.lines() {
        // "00012340 <name>:" opens a function.
        if let Some(start) = line.find(" <")
            && line.ends_with(">:")
        {
            symbol = line[start + 2..line.len() - 2].to_string();
            continue;
        }
        // "   12345:\tmnemonic operands"
        let Some((address, instruction)) = line.split_once(":\t") else {
            continue;
        };
        if !address.trim().chars().all(|c| c.is_ascii_hexdigit()) || address.trim().is_empty() {
            continue;
        }
        instructions += 1;
        if let Some(class) = classify(instruction) {
            findings.push(Finding {
                class,
                symbol: symbol.clone(),
                line: line.trim().to_string(),
            });
        }
    }
    (instructions, findings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_p6_sse_and_long_nops_and_allows_pentium_code() {
        assert_eq!(classify("cmovne %eax,%ebx"), Some(Forbidden::P6));
        assert_eq!(classify("fcmovbe %st(1),%st"), Some(Forbidden::P6));
        assert_eq!(classify("fucomip %st(1),%st"), Some(Forbidden::P6));
        assert_eq!(classify("fcomi %st(2),%st"), Some(Forbidden::P6));
        assert_eq!(classify("nopw 0x0(%eax,%eax,1)"), Some(Forbidden::LongNop));
        assert_eq!(classify("movsd 0x8(%esp),%xmm0"), Some(Forbidden::Sse));
        assert_eq!(classify("stmxcsr 0x4(%esp)"), Some(Forbidden::Sse));
        assert_eq!(classify("lock mfence"), Some(Forbidden::Sse));
        for allowed in [
            "fucompp",
            "fnstsw %ax",
            "sahf",
            "lock cmpxchg8b (%esi)",
            "movq %mm0,(%eax)",
            "fldl 0x10(%esp)",
            "nop",
            "xchg %ax,%ax",
            "jne 1234 <f+0x10>",
        ] {
            assert_eq!(classify(allowed), None, "{allowed}");
        }
    }

    #[test]
    fn scan_names_the_function_of_each_finding() {
        let dump = "\
target:     file format elf32-i386

Disassembly of section .text:

00001000 <good>:
    1000:\tfldl   0x4(%esp)
    1004:\tret
00001010 <bad>:
    1010:\tcmove  %ecx,%eax
    1013:\tmovss  %xmm0,(%eax)
";
        let (count, findings) = scan(dump);
        assert_eq!(count, 4);
        assert_eq!(findings.len(), 2);
        assert_eq!(findings[0].symbol, "bad");
        assert_eq!(findings[0].class, Forbidden::P6);
        assert_eq!(findings[1].class, Forbidden::Sse);
    }
}
