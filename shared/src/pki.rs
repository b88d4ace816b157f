//! The team's PKI: one CA per team and one certificate per node, for the transport's mutual TLS
//! ([`crate::transport::TlsFiles`]) and its access control, which admits commands by the peer
//! certificate's common name.
//!
//! - [`init`] makes the team CA (`ca.pem`, `ca.key`): an EC P-256 key, common name
//!   `tandem <team> CA`. It never overwrites a CA: a new CA would silently cut every node
//!   issued by the old one off the team.
//! - [`issue`] signs a node's certificate (`<name>.pem`, `<name>.key`) with that CA: common
//!   name = the node's name (what [`crate::transport::Pairing`] names),
//!   subject alternative names = the hosts it is reached at (Zenoh's TLS checks the dialled
//!   host against them), extended key usage serverAuth and clientAuth (every node is both: the
//!   follower listens, the leader dials, and both present certificates). Issuing again for a
//!   name replaces its files: that is how a node gets new hosts or a new key.
//! - [`export`] copies one node's files (`ca.pem`, `<name>.pem`, `<name>.key`) out of the
//!   team folder into a folder of that node's own, the one to copy onto its robot: the team
//!   folder also holds the CA key, which signs certificates the whole team trusts, and every
//!   other node's key, which lets whoever reads it command as that node. It refuses a target
//!   that holds the CA key or another node's key (that folder is not one node's); the node's
//!   own three files it replaces, which is how a re-issued node is exported again.
//! - [`check_node_dir`] is what a node runs on its TLS folder before the transport loads it:
//!   it refuses, naming the file, a folder with the CA key (also a temporary file a crash left
//!   while writing one), with another node's key, without one of the node's three files, or
//!   whose private key group or others may read or write on Unix. The transport would load
//!   such a folder without complaint; the mistake is a robot that carries keys it must not
//!   (a stolen robot then stands for the whole team) or a key other accounts can read.
//! - Private keys are written with mode 0600 on Unix, and every file is written to a
//!   temporary file in the same directory and renamed, so that a crash or a full disk never
//!   leaves a half-written certificate or key where the transport would read it.
//! - Validity: from 2000-01-01, so that a robot whose clock has not been set yet (no network
//!   time at boot) still accepts the certificates, to [`VALIDITY_YEARS`] after issuing.

use crate::keys::{NameError, TeamKeys, Topic};
use crate::transport::TlsFiles;
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose, PKCS_ECDSA_P256_SHA256, PublicKeyData, SanType,
};
use std::io::Write;
use std::net::IpAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// The CA certificate's file name in a PKI directory.
pub const CA_CERTIFICATE: &str = "ca.pem";
/// The CA private key's file name in a PKI directory.
pub const CA_KEY: &str = "ca.key";
/// The hosts a certificate is issued for when none are given: a node on this machine.
pub const DEFAULT_HOSTS: [&str; 2] = ["localhost", "127.0.0.1"];
/// How long certificates are valid after they are issued. Long, because a field robot is
/// re-issued by hand; short enough that a lost robot's certificate does not outlive the team.
pub const VALIDITY_YEARS: u64 = 10;

/// Why a PKI operation failed.
#[derive(Debug, thiserror::Error)]
pub enum PkiError {
    /// A team or node name that is not a valid key chunk.
    #[error(transparent)]
    Name(#[from] NameError),
    /// A node name that would clash with the CA's own files.
    #[error("node name '{0}' is reserved for the team CA's files")]
    ReservedName(String),
    /// A host that is neither an IP address nor a DNS name.
    #[error("host '{0}' is neither an IP address nor a DNS name")]
    Host(String),
    /// `init` found a CA file already there.
    #[error("{}: a team CA is already there; refusing to overwrite it (every certificate it issued would stop working)", .0.display())]
    CaExists(PathBuf),
    /// `issue` or `load_ca` found no CA.
    #[error("{}: no team CA there; create one with `tandem-leader pki init`", .0.display())]
    MissingCa(PathBuf),
    /// A CA file that is not what `init` writes.
    #[error("{}: {reason}", path.display())]
    BadCa {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A node's TLS folder (or [`export`]'s target) holds the team CA's private key.
    #[error("{}: the team CA's private key is in a node's TLS folder; it must stay off the robots (whoever holds it can issue certificates the whole team trusts): move it away, and copy only the node's files (`tandem-leader pki export`)", .0.display())]
    CaKeyOnNode(PathBuf),
    /// A node's TLS folder (or [`export`]'s target) holds another node's private key.
    #[error("{}: another node's private key is in this node's TLS folder (whoever reads it can act as that node): move it away, and copy only the node's files (`tandem-leader pki export`)", .0.display())]
    ForeignKey(PathBuf),
    /// A node's private key that group or others may read or write (Unix).
    #[error("{}: the private key is open to group or others (mode {mode:04o}); make it the owner's alone: chmod 600 {}", path.display(), path.display())]
    KeyPermissions {
        /// The key file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// One of a node's files (`ca.pem`, `<name>.pem`, `<name>.key`), or its folder, is not there.
    #[error("{}: not there; a node needs ca.pem, NAME.pem and NAME.key (written by `tandem-leader pki issue`, copied to the robot's folder by `tandem-leader pki export`)", .0.display())]
    Missing(PathBuf),
    /// Making or signing a certificate failed.
    #[error("certificate: {0}")]
    Certificate(#[from] rcgen::Error),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> PkiError + '_ {
    move |source| PkiError::Io { path: path.to_owned(), source }
}

/// The files of a team CA.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaFiles {
    /// The CA certificate (PEM): every node's trust root.
    pub certificate: PathBuf,
    /// The CA private key (PEM, PKCS#8): keep it off the robots.
    pub private_key: PathBuf,
}

impl CaFiles {
    /// The CA files in `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        Self { certificate: dir.join(CA_CERTIFICATE), private_key: dir.join(CA_KEY) }
    }
}

/// A node name is a robot name (the rule of [`crate::keys`]): a pairing's certificate names
/// are compared with it, and it names files, so it must not contain `/` or `..`.
fn check_node_name(name: &str) -> Result<(), PkiError> {
    // keys.rs keeps its rule private and checks robot names when it builds a key: one rule,
    // one place.
    TeamKeys::new("pki")?.key(name, Topic::Status)?;
    if name == "ca" {
        return Err(PkiError::ReservedName(name.to_owned()));
    }
    Ok(())
}

/// A subject alternative name for `host`: an IP address, or a DNS name (labels of letters,
/// digits and `-`, optionally a leading `*.` wildcard).
fn san(host: &str) -> Result<SanType, PkiError> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(SanType::IpAddress(ip));
    }
    let bad = || PkiError::Host(host.to_owned());
    let labels = host.strip_prefix("*.").unwrap_or(host);
    let valid = !labels.is_empty()
        && host.len() <= 253
        && labels.split('.').all(|label| {
            (1..=63).contains(&label.len())
                && !label.starts_with('-')
                && !label.ends_with('-')
                && label.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
        });
    if !valid {
        return Err(bad());
    }
    Ok(SanType::DnsName(host.try_into().map_err(|_| bad())?))
}

/// Validity as module doc says: from 2000-01-01 to [`VALIDITY_YEARS`] from now.
fn set_validity(params: &mut CertificateParams) {
    let now = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default();
    params.not_before = rcgen::date_time_ymd(2000, 1, 1);
    params.not_after = rcgen::date_time_ymd(1970, 1, 1)
        + now
        + Duration::from_secs(VALIDITY_YEARS * 365 * 24 * 3600);
}

/// Writes `contents` to a temporary file next to `path`, flushed to disk, with `mode` on
/// Unix; the caller renames it into place. The temporary name is unique to this process and
/// starts with `.`, so it is never taken for a certificate. It is created afresh (a stale one
/// from a crash is removed first), so a key is never written through a planted symlink.
fn write_temporary(path: &Path, contents: &str, mode: u32) -> Result<PathBuf, PkiError> {
    let file_name = path.file_name().unwrap_or_default().to_string_lossy();
    let temporary = path.with_file_name(format!(".{file_name}.{}.tmp", std::process::id()));
    let _ = std::fs::remove_file(&temporary);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(mode);
    }
    #[cfg(not(unix))]
    let _ = mode;
    let result = options.open(&temporary).and_then(|mut file| {
        // Exactly `mode`, whatever the umask.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            file.set_permissions(std::fs::Permissions::from_mode(mode))?;
        }
        file.write_all(contents.as_bytes())?;
        file.sync_all()
    });
    match result {
        Ok(()) => Ok(temporary),
        Err(source) => {
            let _ = std::fs::remove_file(&temporary);
            Err(PkiError::Io { path: temporary, source })
        }
    }
}

/// Mode of certificates: anyone may read them.
const PUBLIC_MODE: u32 = 0o644;
/// Mode of private keys: the owner only.
const PRIVATE_MODE: u32 = 0o600;

/// Writes `(path, contents, mode)` files: all to temporary files first, then each renamed
/// into place (replacing what is there) or, with `no_clobber`, hard-linked into place, which
/// fails if the file exists even when another process created it a moment ago.
fn write_files(files: &[(&Path, &str, u32)], no_clobber: bool) -> Result<(), PkiError> {
    let mut temporaries = Vec::with_capacity(files.len());
    for &(path, contents, mode) in files {
        match write_temporary(path, contents, mode) {
            Ok(temporary) => temporaries.push(temporary),
            Err(error) => {
                for temporary in &temporaries {
                    let _ = std::fs::remove_file(temporary);
                }
                return Err(error);
            }
        }
    }
    let mut result = Ok(());
    for (&(path, _, _), temporary) in files.iter().zip(&temporaries) {
        if result.is_ok() {
            result = if no_clobber {
                match std::fs::hard_link(temporary, path) {
                    Ok(()) => Ok(()),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                        Err(PkiError::CaExists(path.to_owned()))
                    }
                    // A file system without hard links (a FAT memory stick): check, then
                    // rename, which only loses to a CA created in between.
                    Err(_) if path.exists() => Err(PkiError::CaExists(path.to_owned())),
                    Err(_) => std::fs::rename(temporary, path).map_err(io_error(path)),
                }
            } else {
                std::fs::rename(temporary, path).map_err(io_error(path))
            };
        }
        let _ = std::fs::remove_file(temporary);
    }
    result
}

/// Where node `name`'s files are in the team folder `dir`, as [`issue`] writes them: what a
/// node passes to the transport.
pub fn node_files(dir: &Path, name: &str) -> TlsFiles {
    TlsFiles {
        ca: dir.join(CA_CERTIFICATE),
        certificate: dir.join(format!("{name}.pem")),
        private_key: dir.join(format!("{name}.key")),
    }
}

/// Creates the team CA in `dir` (created if missing): `ca.pem` and `ca.key`. Refuses, naming
/// the file, if either is already there.
pub fn init(dir: &Path, team: &str) -> Result<CaFiles, PkiError> {
    TeamKeys::new(team)?;
    let files = CaFiles::in_dir(dir);
    for path in [&files.certificate, &files.private_key] {
        if path.exists() {
            return Err(PkiError::CaExists(path.clone()));
        }
    }
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let key = KeyPair::generate_for(&PKCS_ECDSA_P256_SHA256)?;
    let mut params = CertificateParams::default();
    params.distinguished_name = DistinguishedName::new();
    params.distinguished_name.push(DnType::CommonName, format!("tandem {team} CA"));
    // Path length 0: the CA signs nodes only, never another CA.
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    set_validity(&mut params);
    let certificate = params.self_signed(&key)?;
    // The key first: if the certificate cannot be placed, no CA certificate exists without
    // its key. A stray key alone still makes `init` refuse, which asks a human to look.
    write_files(
        &[
            (&files.private_key, &key.serialize_pem(), PRIVATE_MODE),
            (&files.certificate, &certificate.pem(), PUBLIC_MODE),
        ],
        true,
    )?;
    Ok(files)
}

/// A team CA loaded back for issuing.
pub struct TeamCa {
    issuer: Issuer<'static, KeyPair>,
    files: CaFiles,
}

impl std::fmt::Debug for TeamCa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Issuer's Debug elides the key.
        f.debug_struct("TeamCa").field("issuer", &self.issuer).field("files", &self.files).finish()
    }
}

/// Loads the team CA of `dir`, checking that `ca.pem` is a CA certificate and that `ca.key`
/// is its key (a mismatched key would sign certificates that no node accepts).
pub fn load_ca(dir: &Path) -> Result<TeamCa, PkiError> {
    let files = CaFiles::in_dir(dir);
    let read = |path: &PathBuf| {
        std::fs::read_to_string(path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                PkiError::MissingCa(path.clone())
            } else {
                PkiError::Io { path: path.clone(), source }
            }
        })
    };
    let certificate_pem = read(&files.certificate)?;
    let key_pem = read(&files.private_key)?;
    let bad = |path: &PathBuf, reason: String| PkiError::BadCa { path: path.clone(), reason };
    let key = KeyPair::from_pem(&key_pem)
        .map_err(|e| bad(&files.private_key, format!("not a private key: {e}")))?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(certificate_pem.as_bytes())
        .map_err(|e| bad(&files.certificate, format!("not a PEM certificate: {e}")))?;
    let certificate =
        pem.parse_x509().map_err(|e| bad(&files.certificate, format!("not a certificate: {e}")))?;
    if !certificate.is_ca() {
        return Err(bad(&files.certificate, "not a CA certificate".into()));
    }
    if certificate.public_key().raw != key.subject_public_key_info().as_slice() {
        return Err(bad(&files.private_key, format!("not the key of {CA_CERTIFICATE}")));
    }
    let issuer = Issuer::from_ca_cert_der(&pem.contents.clone().into(), key)
        .map_err(|e| bad(&files.certificate, e.to_string()))?;
    Ok(TeamCa { issuer, files })
}

impl TeamCa {
    /// The CA's files.
    pub fn files(&self) -> &CaFiles {
        &self.files
    }

    /// Signs a new key for node `name`, reachable at `hosts` ([`DEFAULT_HOSTS`] if empty), and
    /// writes `<name>.pem` and `<name>.key` next to the CA, replacing earlier ones.
    pub fn issue(&self, name: &str, hosts: &[String]) -> Result<TlsFiles, PkiError> {
        check_node_name(name)?;
        let default_hosts: Vec<String> = DEFAULT_HOSTS.iter().map(|h| h.to_string()).collect();
        let hosts = if hosts.is_empty() { &default_hosts } else { hosts };
        let mut params = CertificateParams::default();
        params.subject_alt_names = hosts.iter().map(|h| san(h)).collect::<Result<_, _>>()?;
        params.distinguished_name = DistinguishedName::new();
        params.distinguished_name.push(DnType::CommonName, name);
        params.is_ca = IsCa::ExplicitNoCa;
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages =
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        params.use_authority_key_identifier_extension = true;
        set_validity(&mut params);
        let key = KeyPair::generate_for(&PKCS_ECDSA_P256_SHA256)?;
        let certificate = params.signed_by(&key, &self.issuer)?;
        let dir = self.files.certificate.parent().unwrap_or(Path::new("."));
        let files = TlsFiles { ca: self.files.certificate.clone(), ..node_files(dir, name) };
        write_files(
            &[
                (&files.private_key, &key.serialize_pem(), PRIVATE_MODE),
                (&files.certificate, &certificate.pem(), PUBLIC_MODE),
            ],
            false,
        )?;
        Ok(files)
    }
}

/// Loads the CA of `dir` and issues a certificate for `name` ([`TeamCa::issue`]).
pub fn issue(dir: &Path, name: &str, hosts: &[String]) -> Result<TlsFiles, PkiError> {
    // The name first: a bad name is reported even where there is no CA yet.
    check_node_name(name)?;
    load_ca(dir)?.issue(name, hosts)
}

/// The key file an entry of a folder holds, by the entry's name: `X.key` itself (the
/// extension in any case: a FAT memory stick may show `CA.KEY`), or `.X.key.PID.tmp`, the
/// temporary file of [`write_temporary`] that a crash left, which holds the same key.
fn key_file_name(entry: &str) -> Option<&str> {
    let name = entry
        .strip_prefix('.')
        .and_then(|rest| rest.strip_suffix(".tmp"))
        .and_then(|rest| rest.rsplit_once('.'))
        .filter(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        .map_or(entry, |(name, _)| name);
    let bytes = name.as_bytes();
    (bytes.len() >= 4 && bytes[bytes.len() - 4..].eq_ignore_ascii_case(b".key")).then_some(name)
}

/// Refuses `dir`, naming the file, if it holds any private key but node `name`'s own: the CA
/// key first (the graver), then the first other key by name, so the report does not depend on
/// the order the file system lists them in.
fn check_only_own_key(dir: &Path, name: &str) -> Result<(), PkiError> {
    let own = format!("{name}.key");
    let entries = std::fs::read_dir(dir).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            PkiError::Missing(dir.to_owned())
        } else {
            PkiError::Io { path: dir.to_owned(), source }
        }
    })?;
    let mut foreign = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io_error(dir))?;
        let entry_name = entry.file_name();
        let Some(key) = key_file_name(&entry_name.to_string_lossy()).map(str::to_owned) else {
            continue;
        };
        if key.eq_ignore_ascii_case(CA_KEY) {
            return Err(PkiError::CaKeyOnNode(entry.path()));
        }
        if key != own {
            foreign.push(entry.path());
        }
    }
    match foreign.into_iter().min() {
        Some(path) => Err(PkiError::ForeignKey(path)),
        None => Ok(()),
    }
}

/// Checks that `dir` is node `name`'s TLS folder and nothing more, before the transport loads
/// it (see the module doc): it holds `ca.pem`, `<name>.pem` and `<name>.key`; no CA key and no
/// other node's key; and on Unix the key is the owner's alone (mode `& 0o077 == 0`). Returns
/// the files, as [`node_files`] does.
pub fn check_node_dir(dir: &Path, name: &str) -> Result<TlsFiles, PkiError> {
    // The name names files: `../x` must not reach out of the folder.
    check_node_name(name)?;
    check_only_own_key(dir, name)?;
    let files = node_files(dir, name);
    for path in [&files.ca, &files.certificate, &files.private_key] {
        let metadata = std::fs::metadata(path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                PkiError::Missing(path.clone())
            } else {
                PkiError::Io { path: path.clone(), source }
            }
        })?;
        if !metadata.is_file() {
            return Err(PkiError::Io {
                path: path.clone(),
                source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file"),
            });
        }
        #[cfg(unix)]
        if path == &files.private_key {
            use std::os::unix::fs::PermissionsExt;
            // Group or others: TLS would load the key all the same, and another account on the
            // robot's computer (or the next one the memory stick is plugged into) could read
            // it, or replace it with its own.
            let mode = metadata.permissions().mode() & 0o7777;
            if mode & 0o077 != 0 {
                return Err(PkiError::KeyPermissions { path: path.clone(), mode });
            }
        }
    }
    Ok(files)
}

/// Creates `dir` (and missing parents) for one node's files: mode 0700 on Unix, whatever the
/// umask, so that no other account lists or reads it.
fn create_private_dir(dir: &Path) -> Result<(), PkiError> {
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        builder.mode(0o700);
        builder.create(dir).map_err(io_error(dir))?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(io_error(dir))
    }
    #[cfg(not(unix))]
    builder.create(dir).map_err(io_error(dir))
}

/// Copies node `name`'s files (`ca.pem`, `<name>.pem`, `<name>.key`) from the team folder
/// `dir` into `to`, the folder to put on that node's robot (see the module doc), and checks the
/// result with [`check_node_dir`]. `to` is created with mode 0700 if absent; the key is written
/// with mode 0600, every file through a temporary file and a rename. Never copies the CA key or
/// another node's files; refuses, writing nothing, if `to` holds the CA key or another node's
/// key, and replaces the node's own files there.
pub fn export(dir: &Path, name: &str, to: &Path) -> Result<TlsFiles, PkiError> {
    check_node_name(name)?;
    let from = node_files(dir, name);
    let read = |path: &PathBuf| {
        std::fs::read_to_string(path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                PkiError::Missing(path.clone())
            } else {
                PkiError::Io { path: path.clone(), source }
            }
        })
    };
    let ca = read(&from.ca)?;
    let certificate = read(&from.certificate)?;
    let key = read(&from.private_key)?;
    if to.is_dir() {
        // Also refuses exporting into the team folder itself.
        check_only_own_key(to, name)?;
    } else {
        create_private_dir(to)?;
    }
    let files = node_files(to, name);
    // The key first, as `issue` writes it: a certificate is never placed without its key.
    write_files(
        &[
            (&files.private_key, &key, PRIVATE_MODE),
            (&files.certificate, &certificate, PUBLIC_MODE),
            (&files.ca, &ca, PUBLIC_MODE),
        ],
        false,
    )?;
    check_node_dir(to, name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_are_ip_addresses_or_dns_names() {
        for ok in ["127.0.0.1", "::1", "localhost", "go2-f.local", "*.team.lan", "a-b.c"] {
            san(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
        for bad in ["", "a..b", "-a", "a_b", "h st", "é.lan", "*.", "a/b"] {
            assert!(matches!(san(bad), Err(PkiError::Host(_))), "{bad}");
        }
    }

    #[test]
    fn node_names_follow_the_robot_rule_and_spare_the_ca() {
        check_node_name("leader").unwrap();
        check_node_name("go2-f_1").unwrap();
        for bad in ["", "Leader", "../x", "a/b", "a.b", "ca"] {
            assert!(check_node_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn key_files_are_found_by_name_and_in_leftover_temporaries() {
        for (entry, key) in [
            ("f.key", "f.key"),
            ("CA.KEY", "CA.KEY"),
            (".key", ".key"),
            (".ca.key.1234.tmp", "ca.key"),
            (".leader.key.7.tmp", "leader.key"),
        ] {
            assert_eq!(key_file_name(entry), Some(key), "{entry}");
        }
        for entry in ["ca.pem", "f.pem", ".ca.pem.12.tmp", "key", "f.key.bak", "é"] {
            assert_eq!(key_file_name(entry), None, "{entry}");
        }
    }
}
