//! The hand-written header `include/pgap.h` agrees with the library: every prototype matches the
//! Rust `extern "C"` function of the same name (parameter types and names, return type), the
//! error codes have the Rust values, both headers compile as C11 and C++11 without warnings, and
//! `pgap_messages.h` asserts the size, alignment and every field offset of each of its structs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn messages_include() -> PathBuf {
    crate_dir().join("../../interfaces/include")
}

fn normalize(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ").replace("( ", "(").replace(" )", ")").replace(" ,", ",")
}

/// A Rust FFI type as it is spelled in C.
fn rust_to_c(ty: &str) -> String {
    let ty = ty.trim();
    if let Some(inner) = ty.strip_prefix("*mut ") {
        return format!("{} *", rust_to_c(inner)).replace("* *", "**");
    }
    if let Some(inner) = ty.strip_prefix("*const ") {
        return format!("const {} *", rust_to_c(inner)).replace("* *", "**");
    }
    match ty {
        "c_int" => "int".into(),
        "c_char" => "char".into(),
        "u32" => "uint32_t".into(),
        "u64" => "uint64_t".into(),
        other => other.into(),
    }
}

/// name → (C return type, [(C parameter type, name)]) of every `extern "C" fn` in the source.
fn rust_functions() -> BTreeMap<String, (String, Vec<(String, String)>)> {
    let src = std::fs::read_to_string(crate_dir().join("src/lib.rs")).unwrap();
    let mut out = BTreeMap::new();
    for chunk in src.split("extern \"C\" fn ").skip(1) {
        let sig = normalize(&chunk[..chunk.find('{').unwrap()]);
        let (name, rest) = sig.split_once('(').unwrap();
        let close = rest.rfind(')').unwrap();
        let params = rest[..close].trim().trim_end_matches(',');
        let ret = rest[close + 1..].trim().strip_prefix("->").map_or("void".to_owned(), rust_to_c);
        let params = if params.is_empty() {
            vec![]
        } else {
            params
                .split(',')
                .map(|p| {
                    let (n, t) = p.split_once(':').unwrap();
                    (rust_to_c(t), n.trim().to_owned())
                })
                .collect()
        };
        out.insert(name.trim().to_owned(), (ret, params));
    }
    out
}

/// The same for every prototype in the header.
fn header_functions() -> BTreeMap<String, (String, Vec<(String, String)>)> {
    let text = std::fs::read_to_string(crate_dir().join("include/pgap.h")).unwrap();
    // Drop comments and preprocessor lines, then split statements.
    let mut code = String::new();
    let mut rest = text.as_str();
    while let Some(start) = rest.find("/*") {
        code.push_str(&rest[..start]);
        rest = &rest[start + rest[start..].find("*/").unwrap() + 2..];
    }
    code.push_str(rest);
    let code: String = code.lines().filter(|l| !l.trim_start().starts_with('#')).collect::<Vec<_>>().join("\n");
    let mut out = BTreeMap::new();
    for stmt in code.split(';') {
        let stmt = normalize(stmt);
        if !stmt.contains('(') || stmt.starts_with("typedef") || stmt.starts_with("extern") || stmt.starts_with('}') {
            continue;
        }
        let (head, params) = stmt.split_once('(').unwrap();
        let params = params.strip_suffix(')').unwrap();
        // "const char *pgap_last_error_message" → return type and name.
        let split = head.rfind([' ', '*']).unwrap();
        let name = head[split + 1..].to_owned();
        let ret = normalize(&head[..=split]);
        let params = if params == "void" {
            vec![]
        } else {
            params
                .split(',')
                .map(|p| {
                    let p = p.trim();
                    let split = p.rfind([' ', '*']).unwrap();
                    (normalize(&p[..=split]), p[split + 1..].to_owned())
                })
                .collect()
        };
        out.insert(name, (ret, params));
    }
    out
}

#[test]
fn every_prototype_matches_the_rust_function() {
    let rust = rust_functions();
    let header = header_functions();
    assert!(rust.len() >= 28, "parsed {} Rust functions", rust.len());
    let names = |m: &BTreeMap<String, _>| m.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&header), names(&rust), "the header declares exactly the library's functions");
    for (name, sig) in &rust {
        assert_eq!(&header[name], sig, "prototype of {name}");
    }
}

fn compile(compiler: &str, std: &str, source: &str, ext: &str) {
    // One directory per call: the tests run in parallel threads of one process, and one call's
    // clean-up must not remove another's source.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("pgap-header-{}-{compiler}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join(format!("check.{ext}"));
    std::fs::write(&src, source).unwrap();
    let out = Command::new(compiler)
        .args([std, "-Wall", "-Wextra", "-Werror", "-pedantic", "-fsyntax-only"])
        .arg("-I")
        .arg(crate_dir().join("include"))
        .arg("-I")
        .arg(messages_include())
        .arg(&src)
        .output()
        .unwrap_or_else(|e| panic!("the system compiler '{compiler}' is needed for this test: {e}"));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(out.status.success(), "{compiler} {std}: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn headers_compile_as_c_and_cpp_and_the_codes_are_the_library_s() {
    let mut c = String::from("#include \"pgap.h\"\n");
    for (name, value) in [
        ("PGAP_OK", pgap::PGAP_OK),
        ("PGAP_ERR_NULL_ARGUMENT", pgap::PGAP_ERR_NULL_ARGUMENT),
        ("PGAP_ERR_INVALID_ARGUMENT", pgap::PGAP_ERR_INVALID_ARGUMENT),
        ("PGAP_ERR_WRONG_THREAD", pgap::PGAP_ERR_WRONG_THREAD),
        ("PGAP_ERR_BUSY", pgap::PGAP_ERR_BUSY),
        ("PGAP_ERR_NOT_LOANED", pgap::PGAP_ERR_NOT_LOANED),
        ("PGAP_ERR_INVALID_MESSAGE", pgap::PGAP_ERR_INVALID_MESSAGE),
        ("PGAP_ERR_IPC", pgap::PGAP_ERR_IPC),
        ("PGAP_ERR_INTERNAL", pgap::PGAP_ERR_INTERNAL),
    ] {
        c.push_str(&format!("PGAP_STATIC_ASSERT({name} == {value}, \"{name}\");\n"));
        // The name function knows every code.
        let got = unsafe { std::ffi::CStr::from_ptr(pgap::pgap_error_name(value)) };
        assert_eq!(got.to_str().unwrap(), name);
    }
    c.push_str("int main(void) { return 0; }\n");
    compile("cc", "-std=c11", &c, "c");
    compile("c++", "-std=c++11", &c.replace("(void)", "()"), "cpp");
}

/// `typedef struct pgap_X { fields } pgap_X;` → (struct, [field]).
fn header_structs(text: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find("typedef struct ") {
        rest = &rest[start + "typedef struct ".len()..];
        let Some(open) = rest.find('{') else { break };
        let name = rest[..open].trim().to_owned();
        let close = rest.find('}').unwrap();
        let mut body = rest[open + 1..close].to_owned();
        while let Some(c) = body.find("/*") {
            let end = c + body[c..].find("*/").unwrap() + 2;
            body.replace_range(c..end, "");
        }
        let fields = body
            .split(';')
            .map(str::trim)
            .filter(|f| !f.is_empty())
            .map(|f| {
                let f = f.split('[').next().unwrap().trim();
                f.rsplit([' ', '*']).next().unwrap().to_owned()
            })
            .collect();
        out.push((name, fields));
        rest = &rest[close..];
    }
    out
}

#[test]
fn the_message_header_asserts_every_size_alignment_and_offset() {
    let path: &Path = &messages_include().join("pgap_messages.h");
    let text = std::fs::read_to_string(path).unwrap();
    let structs = header_structs(&text);
    assert!(structs.len() >= 13, "{structs:?}");
    let mut missing = Vec::new();
    for (name, fields) in &structs {
        for needle in
            [format!("PGAP_STATIC_ASSERT(sizeof({name}) =="), format!("PGAP_STATIC_ASSERT(PGAP_ALIGNOF({name}) ==")]
        {
            if !text.contains(&needle) {
                missing.push(needle);
            }
        }
        for f in fields {
            let needle = format!("PGAP_STATIC_ASSERT(offsetof({name}, {f}) ==");
            if !text.contains(&needle) {
                missing.push(needle);
            }
        }
    }
    assert!(missing.is_empty(), "pgap_messages.h lacks: {missing:#?}");
    // In C the macro is the C11 keyword itself.
    assert!(text.contains("#define PGAP_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)"));
    // And the asserts hold in both languages.
    let probe = "#include \"pgap_messages.h\"\nint main(void) { return 0; }\n";
    compile("cc", "-std=c11", probe, "c");
    compile("c++", "-std=c++11", &probe.replace("(void)", "()"), "cpp");
}
