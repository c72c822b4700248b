//! A drive's EtherCAT Slave Information file (ESI, ETG.2000: the XML its vendor ships, root
//! `<EtherCATInfo>`), read for what a loop needs of it, and the PDOs chosen for a loop.
//!
//! The file is the drive's own description: its identity (vendor, product code, revision),
//! its mailbox and what its CoE can do (SDO information, PDO assignment and configuration),
//! the commands a configuration tool sends on the way to OP, its object dictionary (types,
//! access, PDO mappability, defaults), its PDOs with their entries and exclusions, and its
//! distributed-clock modes. For a drive that answers no SDO information (`SdoInfo` false) it
//! is the only dictionary there is: what a MainDevice may map, and how wide each object is,
//! can be learnt from the file alone before the drive is ever on a bus.
//!
//! [`choose_pdos`] turns the objects a loop needs into an assignment for 0x1C12 and 0x1C13:
//! fixed PDOs where some set of them carries every needed object, else one configurable PDO
//! per direction with exactly the needed objects, else a refusal that names the object.
//!
//! Reading never panics on what a file holds: a file that is not XML, not an ESI file, or that
//! lacks an element this reader relies on is an [`EsiError`] naming the file, the line and the
//! element. What the reader has no use for is left alone, and a data type it does not know
//! keeps its name and size with no [`DataType`].

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::Path;

use roxmltree::{Document, Node};

use crate::od::{DataType, Mapped};
use crate::servo;

/// Why an ESI file cannot be read, or holds no device asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EsiError {
    #[error("{file}: {message}")]
    Read { file: String, message: String },
    #[error("{file}: not XML: {message}")]
    Xml { file: String, message: String },
    #[error("{file}: the root element is <{root}>, not <EtherCATInfo>: not an ESI file")]
    NotEsi { file: String, root: String },
    #[error("{file}:{line}: {at} has no {what}")]
    Missing {
        file: String,
        line: u32,
        at: String,
        what: String,
    },
    #[error("{file}:{line}: {at}: {what} \"{value}\" is not {expected}")]
    Invalid {
        file: String,
        line: u32,
        at: String,
        what: String,
        value: String,
        expected: &'static str,
    },
    #[error("{file} describes no device with product code {product:#x}{revision}; it has {has}")]
    NoDevice {
        file: String,
        product: u32,
        /// Empty, or " and revision 0x…".
        revision: String,
        has: String,
    },
}

/// One ESI file: the vendor (given once for the whole file) and the devices it describes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EsiFile {
    /// The name errors give the file.
    pub file: String,
    pub vendor: u32,
    pub devices: Vec<Device>,
}

/// What the SII and 0x1018 of a drive carry, and what an ESI device is found by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct DeviceId {
    pub vendor: u32,
    pub product: u32,
    pub revision: u32,
}

impl fmt::Display for DeviceId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:#x}:{:#x} rev {:#x}",
            self.vendor, self.product, self.revision
        )
    }
}

/// One `<Device>` of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Device {
    pub id: DeviceId,
    /// The first `<Name>`, whatever its language.
    pub name: String,
    /// The text of `<Type>`: the vendor's short name of the product.
    pub type_name: String,
    /// `None` for a device without CoE, whose PDOs can be neither assigned nor mapped.
    pub coe: Option<Coe>,
    /// Empty when the file has no dictionary (it may still list PDOs).
    pub objects: BTreeMap<u16, EsiObject>,
    pub rx_pdos: Vec<Pdo>,
    pub tx_pdos: Vec<Pdo>,
    pub dc_modes: Vec<DcMode>,
}

/// What the device's CANopen over EtherCAT does, from `<Mailbox><CoE>`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Coe {
    /// It answers SDO information requests (its dictionary can be read off the bus).
    pub sdo_info: bool,
    /// 0x1C12/0x1C13 may be written: PDOs can be chosen.
    pub pdo_assign: bool,
    /// The mapping of its configurable PDOs may be written.
    pub pdo_config: bool,
    pub complete_access: bool,
    pub init_cmds: Vec<InitCmd>,
}

/// An SDO download the vendor has a configuration tool send at a state transition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InitCmd {
    /// "PS", "IP", "SO", …: the transitions it is sent at.
    pub transitions: Vec<String>,
    pub index: u16,
    pub sub: u8,
    pub data: Vec<u8>,
    pub comment: String,
}

/// One object of the dictionary, its subentries flattened: a variable has subindex 0 only; a
/// record or array has its subindex 0 and its elements, in subindex order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EsiObject {
    pub index: u16,
    pub name: String,
    pub type_name: String,
    pub entries: Vec<EsiEntry>,
}

impl EsiObject {
    pub fn entry(&self, sub: u8) -> Option<&EsiEntry> {
        self.entries.iter().find(|e| e.sub == sub)
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EsiEntry {
    pub sub: u8,
    pub name: String,
    /// The ETG.2000 name of its type (`UINT`, `DINT`, `STRING(10)`, `BOOL`, `INT24`, …).
    pub type_name: String,
    /// The type as the dictionary of [`crate::od`] holds it, when it has one.
    pub data_type: Option<DataType>,
    pub bits: u32,
    pub access: Access,
    pub mappable: Mappable,
    /// Its default value's little-endian bytes, from `<DefaultData>`, `<DefaultValue>` or
    /// `<DefaultString>`.
    pub default: Option<Vec<u8>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    ReadWrite,
    /// Writable in PRE-OP only (`<Access WriteRestrictions="PreOP">rw</Access>`), as PDO
    /// mappings and assignments are.
    ReadWritePreOp,
    WriteOnly,
}

/// Where an entry may be mapped, from `<PdoMapping>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mappable {
    No,
    /// Into RxPDOs (outputs of the MainDevice).
    Rx,
    /// Into TxPDOs (inputs).
    Tx,
    Both,
}

impl Mappable {
    pub fn allows(self, direction: Direction) -> bool {
        matches!(
            (self, direction),
            (Mappable::Both, _) | (Mappable::Rx, Direction::Rx) | (Mappable::Tx, Direction::Tx)
        )
    }
}

/// A PDO's direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// RxPDO: MainDevice → drive, the loop's outputs (commands), assigned in 0x1C12.
    Rx,
    /// TxPDO: drive → MainDevice, the loop's inputs (measurements), assigned in 0x1C13.
    Tx,
}

impl Direction {
    /// The sync manager's PDO assignment object.
    pub fn assign_object(self) -> u16 {
        match self {
            Direction::Rx => servo::RXPDO_ASSIGN,
            Direction::Tx => servo::TXPDO_ASSIGN,
        }
    }

    fn pdo_word(self) -> &'static str {
        match self {
            Direction::Rx => "RxPDO",
            Direction::Tx => "TxPDO",
        }
    }
}

/// One `<RxPdo>` or `<TxPdo>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pdo {
    pub index: u16,
    pub name: String,
    /// Its mapping cannot be written; the entries are what it carries.
    pub fixed: bool,
    /// It is assigned in every configuration.
    pub mandatory: bool,
    /// The sync manager it is assigned to by default, if it is.
    pub sm: Option<u8>,
    /// PDOs that cannot be assigned together with this one.
    pub excludes: Vec<u16>,
    pub entries: Vec<PdoEntry>,
}

impl Pdo {
    fn carries(&self, index: u16, sub: u8) -> bool {
        self.entries
            .iter()
            .any(|e| !e.is_padding() && e.index == index && e.sub == sub)
    }

    /// Its entries as a process image lays them out, if each is whole bytes that a mapping
    /// word can express.
    fn image(&self) -> Option<Vec<Mapped>> {
        self.entries
            .iter()
            .map(|e| mapped(e.index, e.sub, e.bits))
            .collect()
    }
}

/// One mapped entry of a PDO. Index 0 is padding of `bits` bits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoEntry {
    pub index: u16,
    pub sub: u8,
    pub bits: u32,
    pub name: String,
    /// The `<DataType>` the file gives, if any.
    pub data_type: String,
}

impl PdoEntry {
    pub fn is_padding(&self) -> bool {
        self.index == 0
    }
}

/// One `<Dc><OpMode>`: a way of synchronising the drive that a configuration tool offers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DcMode {
    pub name: String,
    pub desc: String,
    /// ESC register 0x0980: 0x0300 runs the cyclic unit with SYNC0, 0 leaves DC off.
    pub assign_activate: u16,
    /// The SYNC0 cycle in ns (0: the MainDevice's cycle), and its `Factor` attribute.
    pub cycle_time_sync0: Option<i64>,
    pub cycle_time_sync0_factor: Option<i32>,
    pub shift_time_sync0: Option<i64>,
}

/// ESC register 0x0980's bit that activates SYNC0.
const SYNC0_ACTIVE: u16 = 0x0200;

impl DcMode {
    pub fn uses_sync0(&self) -> bool {
        self.assign_activate & SYNC0_ACTIVE != 0
    }
}

impl Device {
    pub fn entry(&self, index: u16, sub: u8) -> Option<&EsiEntry> {
        self.objects.get(&index).and_then(|o| o.entry(sub))
    }

    pub fn pdos(&self, direction: Direction) -> &[Pdo] {
        match direction {
            Direction::Rx => &self.rx_pdos,
            Direction::Tx => &self.tx_pdos,
        }
    }

    /// Whether the drive runs only with SYNC0: its file lists DC modes and each of them
    /// activates SYNC0, so no free-run or SM-synchronous mode (AssignActivate without the
    /// SYNC0 bit, "DC Off", "SM-Synchron") is offered. A file without `<Dc>` describes a
    /// drive that is never set to DC, so it is not DC-only. This goes by the file: it is what
    /// a configuration tool offers, and a drive may refuse OP without SYNC0 in that case
    /// (AL status code 0x0030).
    pub fn dc_only(&self) -> bool {
        !self.dc_modes.is_empty() && self.dc_modes.iter().all(DcMode::uses_sync0)
    }

    /// "0x9a:0x30924 (Name)", as refusals name the drive.
    fn label(&self) -> String {
        format!(
            "{:#x}:{:#x} ({})",
            self.id.vendor, self.id.product, self.name
        )
    }

    /// "target torque 0x6071:00": the standard's words for a standard object, else the file's.
    fn words(&self, index: u16, sub: u8) -> String {
        let named = self
            .objects
            .get(&index)
            .map(|o| o.name.as_str())
            .filter(|n| !n.is_empty());
        let words = match (servo::object_name(index), named) {
            ("a drive profile object" | "not a standard object", Some(named)) => named,
            ("a drive profile object", None) => "drive profile object",
            ("not a standard object", None) => "object",
            (standard, _) => standard,
        };
        format!("{words} {index:#06x}:{sub:02x}")
    }
}

impl EsiFile {
    /// Reads an ESI file's text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<EsiFile, EsiError> {
        let text = text.strip_prefix('\u{FEFF}').unwrap_or(text);
        let doc = Document::parse(text).map_err(|e| EsiError::Xml {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        Reader { file, doc: &doc }.file(doc.root_element())
    }

    /// Reads an ESI file from disk. Files that are not UTF-8 are read as ISO-8859-1, which
    /// older ESI files declare and whose bytes are their own code points.
    pub fn read(path: impl AsRef<Path>) -> Result<EsiFile, EsiError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| EsiError::Read {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let text = match String::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => e.into_bytes().iter().map(|&b| char::from(b)).collect(),
        };
        EsiFile::parse(&text, &file)
    }

    /// The device of this product code and revision; without a revision, the highest
    /// revision the file has of the product.
    pub fn device(&self, product: u32, revision: Option<u32>) -> Result<&Device, EsiError> {
        self.devices
            .iter()
            .filter(|d| d.id.product == product && revision.is_none_or(|r| d.id.revision == r))
            .max_by_key(|d| d.id.revision)
            .ok_or_else(|| EsiError::NoDevice {
                file: self.file.clone(),
                product,
                revision: revision.map_or(String::new(), |r| format!(" and revision {r:#x}")),
                has: if self.devices.is_empty() {
                    "none".to_string()
                } else {
                    self.devices
                        .iter()
                        .map(|d| format!("{:#x} rev {:#x}", d.id.product, d.id.revision))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            })
    }
}

/// The types of the ETG.2000 base types that [`crate::od`] holds.
pub fn basic_type(name: &str) -> Option<DataType> {
    let name = name.trim();
    if let Some(n) = name
        .strip_prefix("STRING(")
        .and_then(|r| r.strip_suffix(')'))
    {
        return n.parse().ok().map(DataType::Text);
    }
    Some(match name {
        "USINT" | "BYTE" | "UINT8" => DataType::U8,
        "UINT" | "WORD" | "UINT16" => DataType::U16,
        "UDINT" | "DWORD" | "UINT32" => DataType::U32,
        "SINT" | "INT8" => DataType::I8,
        "INT" | "INT16" => DataType::I16,
        "DINT" | "INT32" => DataType::I32,
        "LINT" | "INT64" => DataType::I64,
        "LREAL" | "FLOAT64" => DataType::F64,
        _ => return None,
    })
}

/// A mapping word's form of an entry, if it has one: whole bytes, at most 255 bits.
fn mapped(index: u16, sub: u8, bits: u32) -> Option<Mapped> {
    let bits = u8::try_from(bits)
        .ok()
        .filter(|b| b.is_multiple_of(8) && *b > 0)?;
    Some(Mapped {
        index,
        sub: if index == 0 { 0 } else { sub },
        bits,
    })
}

// ---------------------------------------------------------------------------------------------
// Reading

/// A `<DataType>`: a base type (its size), an array (base type, bounds) or a record (subitems).
struct TypeDef {
    bits: Option<u32>,
    base: Option<String>,
    /// Lower bound and number of elements.
    array: Option<(u32, u32)>,
    items: Vec<ItemDef>,
}

struct ItemDef {
    sub: Option<u8>,
    name: String,
    type_name: String,
    bits: Option<u32>,
    flags: Flags,
}

#[derive(Clone, Copy, Default)]
struct Flags {
    access: Option<Access>,
    mappable: Option<Mappable>,
}

impl Flags {
    /// A subitem's own flags, else its object's.
    fn or(self, object: Flags) -> Flags {
        Flags {
            access: self.access.or(object.access),
            mappable: self.mappable.or(object.mappable),
        }
    }
}

type Types = HashMap<String, TypeDef>;

struct Reader<'f, 'd, 'i> {
    file: &'f str,
    doc: &'d Document<'i>,
}

fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn children<'a, 'i>(node: Node<'a, 'i>, name: &'a str) -> impl Iterator<Item = Node<'a, 'i>> {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

/// An element's text, CDATA included, trimmed.
fn text(node: Node) -> String {
    let all: String = node
        .children()
        .filter(|c| c.is_text())
        .filter_map(|c| c.text())
        .collect();
    all.trim().to_string()
}

fn child_text(node: Node, name: &str) -> Option<String> {
    child(node, name).map(text)
}

/// The first `<Name>`, whatever its `LcId`.
fn name_of(node: Node) -> String {
    child_text(node, "Name").unwrap_or_default()
}

/// An ETG.2000 number: `#x1A00` hexadecimal, else decimal, either signed.
fn number(text: &str) -> Option<i128> {
    let t = text.trim();
    let (negative, t) = match t.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, t),
    };
    let hex = ["#x", "#X", "0x", "0X"]
        .iter()
        .find_map(|p| t.strip_prefix(p));
    let value = match hex {
        Some(h) if !h.is_empty() && h.len() <= 32 && h.bytes().all(|b| b.is_ascii_hexdigit()) => {
            i128::try_from(u128::from_str_radix(h, 16).ok()?).ok()?
        }
        None if !t.is_empty() && t.len() <= 38 && t.bytes().all(|b| b.is_ascii_digit()) => {
            t.parse::<i128>().ok()?
        }
        _ => return None,
    };
    Some(if negative { -value } else { value })
}

/// A hexBinary string: `0800` is the bytes 08 00.
fn hex_bytes(text: &str) -> Option<Vec<u8>> {
    let digits: Vec<u8> = text.bytes().filter(|b| !b.is_ascii_whitespace()).collect();
    if !digits.len().is_multiple_of(2) {
        return None;
    }
    digits
        .chunks(2)
        .map(|pair| {
            let s = std::str::from_utf8(pair).ok()?;
            u8::from_str_radix(s, 16).ok()
        })
        .collect()
}

/// Values shown in a one-line error: no line breaks, not the whole of a huge one.
fn shown(value: &str) -> String {
    let one_line: String = value
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    match one_line.char_indices().nth(40) {
        Some((at, _)) => format!("{}…", &one_line[..at]),
        None => one_line,
    }
}

impl Reader<'_, '_, '_> {
    fn line(&self, node: Node) -> u32 {
        self.doc.text_pos_at(node.range().start).row
    }

    fn missing(&self, node: Node, at: &str, what: &str) -> EsiError {
        EsiError::Missing {
            file: self.file.to_string(),
            line: self.line(node),
            at: at.to_string(),
            what: what.to_string(),
        }
    }

    fn invalid(
        &self,
        node: Node,
        at: &str,
        what: &str,
        value: &str,
        expected: &'static str,
    ) -> EsiError {
        EsiError::Invalid {
            file: self.file.to_string(),
            line: self.line(node),
            at: at.to_string(),
            what: what.to_string(),
            value: shown(value),
            expected,
        }
    }

    fn required<'a, 'i>(
        &self,
        parent: Node<'a, 'i>,
        name: &str,
        at: &str,
    ) -> Result<Node<'a, 'i>, EsiError> {
        child(parent, name).ok_or_else(|| self.missing(parent, at, &format!("<{name}>")))
    }

    fn convert<T: TryFrom<i128>>(
        &self,
        node: Node,
        value: &str,
        at: &str,
        what: &str,
        expected: &'static str,
    ) -> Result<T, EsiError> {
        number(value)
            .and_then(|v| T::try_from(v).ok())
            .ok_or_else(|| self.invalid(node, at, what, value, expected))
    }

    /// The number in a child element, which must be there.
    fn number_in<T: TryFrom<i128>>(
        &self,
        parent: Node,
        name: &str,
        at: &str,
        expected: &'static str,
    ) -> Result<T, EsiError> {
        let node = self.required(parent, name, at)?;
        self.convert(node, &text(node), at, &format!("<{name}>"), expected)
    }

    /// The number in a child element, if there is one.
    fn optional_number_in<T: TryFrom<i128>>(
        &self,
        parent: Node,
        name: &str,
        at: &str,
        expected: &'static str,
    ) -> Result<Option<T>, EsiError> {
        child(parent, name)
            .map(|node| self.convert(node, &text(node), at, &format!("<{name}>"), expected))
            .transpose()
    }

    fn optional_attribute<T: TryFrom<i128>>(
        &self,
        node: Node,
        name: &str,
        at: &str,
        expected: &'static str,
    ) -> Result<Option<T>, EsiError> {
        node.attribute(name)
            .map(|v| self.convert(node, v, at, name, expected))
            .transpose()
    }

    /// A boolean attribute: `true`/`1`, `false`/`0`; absent is false.
    fn flag(&self, node: Node, name: &str, at: &str) -> Result<bool, EsiError> {
        match node.attribute(name).map(str::trim) {
            None => Ok(false),
            Some(v) if v.eq_ignore_ascii_case("true") || v == "1" => Ok(true),
            Some(v) if v.eq_ignore_ascii_case("false") || v == "0" => Ok(false),
            Some(v) => Err(self.invalid(node, at, name, v, "true, false, 1 or 0")),
        }
    }

    fn file(&self, root: Node) -> Result<EsiFile, EsiError> {
        if root.tag_name().name() != "EtherCATInfo" {
            return Err(EsiError::NotEsi {
                file: self.file.to_string(),
                root: shown(root.tag_name().name()),
            });
        }
        let vendor_node = self.required(root, "Vendor", "<EtherCATInfo>")?;
        let vendor = self.number_in(vendor_node, "Id", "<Vendor>", "a 32-bit number")?;
        let descriptions = self.required(root, "Descriptions", "<EtherCATInfo>")?;
        let devices_node = self.required(descriptions, "Devices", "<Descriptions>")?;
        let devices = children(devices_node, "Device")
            .enumerate()
            .map(|(n, d)| self.device(d, n + 1, vendor))
            .collect::<Result<_, _>>()?;
        Ok(EsiFile {
            file: self.file.to_string(),
            vendor,
            devices,
        })
    }

    fn device(&self, node: Node, n: usize, vendor: u32) -> Result<Device, EsiError> {
        let at = format!("<Device> {n}");
        let type_node = self.required(node, "Type", &at)?;
        let at_type = format!("{at} <Type>");
        let product = match type_node.attribute("ProductCode") {
            Some(v) => self.convert(type_node, v, &at_type, "ProductCode", "a 32-bit number")?,
            None => return Err(self.missing(type_node, &at_type, "ProductCode")),
        };
        // The schema makes the revision optional; a device without one is revision 0.
        let revision = self
            .optional_attribute(type_node, "RevisionNo", &at_type, "a 32-bit number")?
            .unwrap_or(0);
        let coe = child(node, "Mailbox")
            .and_then(|m| child(m, "CoE"))
            .map(|c| self.coe(c, &at))
            .transpose()?;
        let mut objects = BTreeMap::new();
        // Files differ in where the dictionary sits under <Profile> (directly, beside a
        // <ChannelInfo>, or in a channel's own <Profile>); the first <Dictionary> below a
        // <Profile> is the device's.
        let dictionary = children(node, "Profile")
            .flat_map(|p| p.descendants())
            .find(|d| d.is_element() && d.tag_name().name() == "Dictionary");
        if let Some(dictionary) = dictionary {
            let types = self.data_types(dictionary, &at)?;
            if let Some(list) = child(dictionary, "Objects") {
                for (k, object) in children(list, "Object").enumerate() {
                    let object = self.object(object, k + 1, &types, &at)?;
                    // An object listed twice keeps its first description, as lookups by
                    // index can give only one.
                    objects.entry(object.index).or_insert(object);
                }
            }
        }
        let pdos = |kind: &'static str| -> Result<Vec<Pdo>, EsiError> {
            children(node, kind)
                .enumerate()
                .map(|(k, p)| self.pdo(p, kind, k + 1, &at))
                .collect()
        };
        let dc_modes = match child(node, "Dc") {
            Some(dc) => children(dc, "OpMode")
                .enumerate()
                .map(|(k, m)| self.dc_mode(m, k + 1, &at))
                .collect::<Result<_, _>>()?,
            None => Vec::new(),
        };
        Ok(Device {
            id: DeviceId {
                vendor,
                product,
                revision,
            },
            name: name_of(node),
            type_name: text(type_node),
            coe,
            objects,
            rx_pdos: pdos("RxPdo")?,
            tx_pdos: pdos("TxPdo")?,
            dc_modes,
        })
    }

    fn coe(&self, node: Node, at: &str) -> Result<Coe, EsiError> {
        let at_coe = format!("{at} <CoE>");
        let init_cmds = children(node, "InitCmd")
            .enumerate()
            .map(|(k, cmd)| {
                let at = format!("{at_coe} <InitCmd> {}", k + 1);
                let index = self.number_in(cmd, "Index", &at, "an object index")?;
                let sub = self
                    .optional_number_in(cmd, "SubIndex", &at, "a subindex")?
                    .unwrap_or(0);
                let data_node = self.required(cmd, "Data", &at)?;
                let data_text = text(data_node);
                let data = hex_bytes(&data_text).ok_or_else(|| {
                    self.invalid(data_node, &at, "<Data>", &data_text, "hex bytes")
                })?;
                Ok(InitCmd {
                    transitions: children(cmd, "Transition").map(text).collect(),
                    index,
                    sub,
                    data,
                    comment: child_text(cmd, "Comment").unwrap_or_default(),
                })
            })
            .collect::<Result<_, EsiError>>()?;
        Ok(Coe {
            sdo_info: self.flag(node, "SdoInfo", &at_coe)?,
            pdo_assign: self.flag(node, "PdoAssign", &at_coe)?,
            pdo_config: self.flag(node, "PdoConfig", &at_coe)?,
            complete_access: self.flag(node, "CompleteAccess", &at_coe)?,
            init_cmds,
        })
    }

    fn flags(&self, node: Node, at: &str) -> Result<Flags, EsiError> {
        let Some(flags) = child(node, "Flags") else {
            return Ok(Flags::default());
        };
        let access = match child(flags, "Access") {
            None => None,
            Some(a) => {
                let value = text(a);
                let pre_op = a
                    .attribute("WriteRestrictions")
                    .is_some_and(|r| r.trim().eq_ignore_ascii_case("PreOP"));
                Some(match value.to_ascii_lowercase().as_str() {
                    "ro" => Access::ReadOnly,
                    // Restrictions to other states (PreOP_SafeOP, …) still allow writes in
                    // PRE-OP, where a MainDevice configures; they read as read-write.
                    "rw" if pre_op => Access::ReadWritePreOp,
                    "rw" => Access::ReadWrite,
                    "wo" => Access::WriteOnly,
                    _ => return Err(self.invalid(a, at, "<Access>", &value, "ro, rw or wo")),
                })
            }
        };
        let mappable = match child(flags, "PdoMapping") {
            None => None,
            Some(m) => {
                let value = text(m);
                Some(match value.to_ascii_uppercase().as_str() {
                    "" => Mappable::No,
                    "R" => Mappable::Rx,
                    "T" => Mappable::Tx,
                    "RT" | "TR" => Mappable::Both,
                    _ => {
                        return Err(self.invalid(m, at, "<PdoMapping>", &value, "R, T, RT or TR"));
                    }
                })
            }
        };
        Ok(Flags { access, mappable })
    }

    fn data_types(&self, dictionary: Node, at: &str) -> Result<Types, EsiError> {
        let mut types = Types::new();
        let Some(list) = child(dictionary, "DataTypes") else {
            return Ok(types);
        };
        for (k, node) in children(list, "DataType").enumerate() {
            let at = format!("{at} <DataType> {}", k + 1);
            let Some(name) = child_text(node, "Name").filter(|n| !n.is_empty()) else {
                return Err(self.missing(node, &at, "<Name>"));
            };
            let at = format!("{at} ({name})");
            let bits = self.optional_number_in(node, "BitSize", &at, "a bit size")?;
            let array = match child(node, "ArrayInfo") {
                Some(info) => {
                    let lbound: u32 = self
                        .optional_number_in(info, "LBound", &at, "a subindex")?
                        .unwrap_or(0);
                    let elements: u32 = self.number_in(info, "Elements", &at, "a count")?;
                    // Each element is a subindex of its object.
                    if u64::from(lbound) + u64::from(elements) > 256 {
                        return Err(self.invalid(
                            info,
                            &at,
                            "<ArrayInfo>",
                            &format!("{elements} elements from {lbound}"),
                            "an array within subindices 0 to 255",
                        ));
                    }
                    Some((lbound, elements))
                }
                None => None,
            };
            let items = children(node, "SubItem")
                .enumerate()
                .map(|(j, item)| {
                    let at = format!("{at} <SubItem> {}", j + 1);
                    Ok(ItemDef {
                        sub: self.optional_number_in(item, "SubIdx", &at, "a subindex")?,
                        name: name_of(item),
                        type_name: child_text(item, "Type").unwrap_or_default(),
                        bits: self.optional_number_in(item, "BitSize", &at, "a bit size")?,
                        flags: self.flags(item, &at)?,
                    })
                })
                .collect::<Result<_, EsiError>>()?;
            types.entry(name).or_insert(TypeDef {
                bits,
                base: child_text(node, "BaseType"),
                array,
                items,
            });
        }
        Ok(types)
    }

    fn object(&self, node: Node, k: usize, types: &Types, at: &str) -> Result<EsiObject, EsiError> {
        let index: u16 = self.number_in(
            node,
            "Index",
            &format!("{at} <Object> {k}"),
            "an object index",
        )?;
        let at = format!("{at} object {index:#06x}");
        let name = name_of(node);
        let type_node = self.required(node, "Type", &at)?;
        let type_name = text(type_node);
        let bits = self.optional_number_in(node, "BitSize", &at, "a bit size")?;
        let flags = self.flags(node, &at)?;
        let info = child(node, "Info");
        let entries = match types.get(&type_name).filter(|t| !t.items.is_empty()) {
            Some(record) => self.record(node, record, types, flags, info, &at)?,
            None => {
                let Some(bits) = bits.or_else(|| size_of(&type_name, types)) else {
                    return Err(self.missing(node, &at, "<BitSize>"));
                };
                vec![EsiEntry {
                    sub: 0,
                    name: name.clone(),
                    data_type: basic_type(&type_name),
                    type_name: type_name.clone(),
                    bits,
                    access: flags.access.unwrap_or(Access::ReadOnly),
                    mappable: flags.mappable.unwrap_or(Mappable::No),
                    default: self.default(info, bits, &at)?,
                }]
            }
        };
        Ok(EsiObject {
            index,
            name,
            type_name,
            entries,
        })
    }

    /// A record's (or array's) subentries: each subitem of its type, an array subitem
    /// expanded into its elements; a subitem without `<SubIdx>` follows the one before it.
    /// Defaults come from the object's `<Info><SubItem>` of the same name, else of the same
    /// position.
    fn record(
        &self,
        node: Node,
        record: &TypeDef,
        types: &Types,
        object_flags: Flags,
        info: Option<Node>,
        at: &str,
    ) -> Result<Vec<EsiEntry>, EsiError> {
        let mut entries: Vec<EsiEntry> = Vec::new();
        let mut next: u32 = 0;
        let mut push = |sub: u32, name: String, type_name: &str, bits: Option<u32>, f: Flags| {
            let Ok(sub) = u8::try_from(sub) else {
                return Err(self.invalid(
                    node,
                    at,
                    "subindex",
                    &sub.to_string(),
                    "a subindex of at most 255",
                ));
            };
            let Some(bits) = bits.or_else(|| size_of(type_name, types)) else {
                return Err(self.missing(node, &format!("{at} subindex {sub}"), "<BitSize>"));
            };
            entries.push(EsiEntry {
                sub,
                name,
                type_name: type_name.to_string(),
                data_type: basic_type(type_name),
                bits,
                access: f.access.unwrap_or(Access::ReadOnly),
                mappable: f.mappable.unwrap_or(Mappable::No),
                default: None,
            });
            Ok(u32::from(sub) + 1)
        };
        for item in &record.items {
            let flags = item.flags.or(object_flags);
            let array = types
                .get(&item.type_name)
                .and_then(|t| t.array.map(|a| (t, a)));
            match (item.sub, array) {
                (Some(sub), _) => {
                    next = push(
                        u32::from(sub),
                        item.name.clone(),
                        &item.type_name,
                        item.bits,
                        flags,
                    )?;
                }
                (None, Some((array, (lbound, elements)))) => {
                    let base = array.base.clone().unwrap_or_default();
                    let element_bits = size_of(&base, types).or_else(|| {
                        array
                            .bits
                            .or(item.bits)
                            .and_then(|b| b.checked_div(elements))
                    });
                    for e in 0..elements {
                        let sub = lbound + e;
                        next = push(
                            sub,
                            format!("SubIndex {sub:03}"),
                            &base,
                            element_bits,
                            flags,
                        )?;
                    }
                }
                (None, None) => {
                    next = push(next, item.name.clone(), &item.type_name, item.bits, flags)?;
                }
            }
        }
        let described: Vec<Node> = info
            .map(|i| children(i, "SubItem").collect())
            .unwrap_or_default();
        for (position, entry) in entries.iter_mut().enumerate() {
            let item = described
                .iter()
                .find(|d| name_of(**d) == entry.name)
                .or_else(|| described.get(position));
            if let Some(item) = item {
                let at = format!("{at}:{:02x}", entry.sub);
                entry.default = self.default(child(*item, "Info"), entry.bits, &at)?;
            }
        }
        entries.sort_by_key(|e| e.sub);
        Ok(entries)
    }

    /// An `<Info>`'s default as little-endian bytes: `<DefaultData>` is them already;
    /// `<DefaultValue>` is a number in the entry's size (a value this reader cannot read as a
    /// number, such as a REAL's, gives none); `<DefaultString>` is its text.
    fn default(
        &self,
        info: Option<Node>,
        bits: u32,
        at: &str,
    ) -> Result<Option<Vec<u8>>, EsiError> {
        let Some(info) = info else {
            return Ok(None);
        };
        if let Some(data) = child(info, "DefaultData") {
            let value = text(data);
            return hex_bytes(&value)
                .map(Some)
                .ok_or_else(|| self.invalid(data, at, "<DefaultData>", &value, "hex bytes"));
        }
        if let Some(value) = child_text(info, "DefaultValue") {
            let size = usize::try_from(bits.div_ceil(8)).unwrap_or(usize::MAX);
            return Ok(number(&value)
                .filter(|_| (1..=16).contains(&size))
                .map(|v| v.to_le_bytes()[..size].to_vec()));
        }
        Ok(child_text(info, "DefaultString").map(String::into_bytes))
    }

    fn pdo(&self, node: Node, kind: &str, k: usize, at: &str) -> Result<Pdo, EsiError> {
        let index: u16 =
            self.number_in(node, "Index", &format!("{at} <{kind}> {k}"), "a PDO index")?;
        let at = format!("{at} <{kind}> {index:#06x}");
        let excludes = children(node, "Exclude")
            .map(|e| self.convert(e, &text(e), &at, "<Exclude>", "a PDO index"))
            .collect::<Result<_, _>>()?;
        let entries = children(node, "Entry")
            .enumerate()
            .map(|(j, entry)| {
                let at = format!("{at}: entry {}", j + 1);
                let index: u16 = self.number_in(entry, "Index", &at, "an object index")?;
                // Padding (index 0) has no subindex in many files.
                let sub = match self.optional_number_in(entry, "SubIndex", &at, "a subindex")? {
                    Some(sub) => sub,
                    None if index == 0 => 0,
                    None => return Err(self.missing(entry, &at, "<SubIndex>")),
                };
                Ok(PdoEntry {
                    index,
                    sub,
                    bits: self.number_in(entry, "BitLen", &at, "a bit length")?,
                    name: name_of(entry),
                    data_type: child_text(entry, "DataType").unwrap_or_default(),
                })
            })
            .collect::<Result<_, EsiError>>()?;
        Ok(Pdo {
            index,
            name: name_of(node),
            fixed: self.flag(node, "Fixed", &at)?,
            mandatory: self.flag(node, "Mandatory", &at)?,
            sm: self.optional_attribute(node, "Sm", &at, "a sync manager")?,
            excludes,
            entries,
        })
    }

    fn dc_mode(&self, node: Node, k: usize, at: &str) -> Result<DcMode, EsiError> {
        let at = format!("{at} <Dc> <OpMode> {k}");
        let cycle = child(node, "CycleTimeSync0");
        Ok(DcMode {
            name: name_of(node),
            desc: child_text(node, "Desc").unwrap_or_default(),
            assign_activate: self.number_in(node, "AssignActivate", &at, "a 16-bit number")?,
            cycle_time_sync0: self.optional_number_in(node, "CycleTimeSync0", &at, "a time")?,
            cycle_time_sync0_factor: match cycle {
                Some(c) => self.optional_attribute(c, "Factor", &at, "a factor")?,
                None => None,
            },
            shift_time_sync0: self.optional_number_in(node, "ShiftTimeSync0", &at, "a time")?,
        })
    }
}

/// The size of a type, from its definition or, for a base type the file does not define, the
/// standard's.
fn size_of(type_name: &str, types: &Types) -> Option<u32> {
    types
        .get(type_name)
        .and_then(|t| t.bits)
        .or_else(|| basic_type(type_name).map(|t| 8 * t.bytes() as u32))
        .or(match type_name {
            "BOOL" | "BIT" => Some(1),
            "REAL" | "FLOAT32" => Some(32),
            "ULINT" | "UINT64" => Some(64),
            _ => None,
        })
}

// ---------------------------------------------------------------------------------------------
// Choosing PDOs

/// How a chosen PDO is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoUse {
    /// Assigned as the file describes it (a fixed PDO): nothing is written to its mapping.
    AsIs,
    /// Its mapping is written first: count 0, the entries, the count.
    Write,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChosenPdo {
    pub index: u16,
    pub how: PdoUse,
    /// What it carries, in order (padding has index 0).
    pub entries: Vec<Mapped>,
}

/// The PDOs of one direction, in the order they are assigned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Assignment {
    /// 0x1C12 (outputs) or 0x1C13 (inputs).
    pub assign: u16,
    pub pdos: Vec<ChosenPdo>,
}

impl Assignment {
    pub fn indices(&self) -> Vec<u16> {
        self.pdos.iter().map(|p| p.index).collect()
    }

    /// The process image of this direction: every entry of every assigned PDO in order,
    /// those the loop does not need included, so that [`servo::offset_of`] finds each needed
    /// one where the drive puts it.
    pub fn image(&self) -> Vec<Mapped> {
        self.pdos.iter().flat_map(|p| p.entries.clone()).collect()
    }
}

/// What [`choose_pdos`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoChoice {
    pub outputs: Assignment,
    pub inputs: Assignment,
}

/// Why no PDOs carry what a loop needs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChoiceError {
    #[error("drive {device} has no object for {object} in any {pdo}, and {why}")]
    NotCarried {
        device: String,
        object: String,
        pdo: &'static str,
        why: &'static str,
    },
    #[error(
        "drive {device} carries {objects} only in {pdo}s that exclude each other or map an \
         object twice, and {why}"
    )]
    Exclusive {
        device: String,
        objects: String,
        pdo: &'static str,
        why: &'static str,
    },
    #[error("drive {device} cannot map {object} into {pdo} {index:#06x}: {why}")]
    NotMappable {
        device: String,
        object: String,
        pdo: &'static str,
        index: u16,
        why: String,
    },
    /// A PDO that is always assigned carries what a process image of whole bytes cannot.
    #[error(
        "drive {device} always assigns {pdo} {index:#06x}, which carries an entry that is not \
         whole bytes"
    )]
    Unusable {
        device: String,
        pdo: &'static str,
        index: u16,
    },
    #[error(
        "drive {device} cannot map {count} objects into {pdo} {index:#06x}: it has room for \
         {room}"
    )]
    TooMany {
        device: String,
        pdo: &'static str,
        index: u16,
        count: usize,
        room: usize,
    },
}

/// How many sets of fixed PDOs the search looks at before it gives up on fixed PDOs: real
/// files have a handful that carry a loop's objects; a file with hundreds must not stall.
const SEARCH_BUDGET: usize = 200_000;

/// The PDOs for a loop that needs `outputs` (RxPDO side, e.g. controlword 0x6040:00 and target
/// torque 0x6071:00) and `inputs` (TxPDO side, e.g. statusword 0x6041:00 and position actual
/// value 0x6064:00), each direction on its own, by these rules in order:
///
/// 1. fixed PDOs, if some set of them carries every needed object: the fewest PDOs, then the
///    fewest bytes (the objects the loop does not need cost bytes on every cycle), then the
///    lowest indices. A set holds the `Mandatory` PDOs, no two PDOs that `<Exclude>` each
///    other, and no object twice. A drive whose assignment cannot be written (no CoE, or
///    `PdoAssign` false) has its default assignment (the PDOs with an `Sm`) and no other.
///    PDOs that are not fixed are not used as the file describes them: what a configurable
///    PDO holds on the drive is whatever was last written or stored there.
/// 2. else, if its CoE can configure PDOs (`PdoConfig`), the first configurable PDO of the
///    direction, written with exactly the needed objects the mandatory PDOs do not carry,
///    each checked against the dictionary (there, mappable in this direction, whole bytes)
///    when the file has one;
/// 3. else a refusal naming the drive and the first needed object no PDO carries.
pub fn choose_pdos(
    device: &Device,
    outputs: &[(u16, u8)],
    inputs: &[(u16, u8)],
) -> Result<PdoChoice, ChoiceError> {
    Ok(PdoChoice {
        outputs: choose(device, Direction::Rx, outputs)?,
        inputs: choose(device, Direction::Tx, inputs)?,
    })
}

fn choose(
    device: &Device,
    direction: Direction,
    needs: &[(u16, u8)],
) -> Result<Assignment, ChoiceError> {
    let mut wanted: Vec<(u16, u8)> = Vec::new();
    for need in needs {
        if !wanted.contains(need) {
            wanted.push(*need);
        }
    }
    let assignable = device.coe.as_ref().is_some_and(|c| c.pdo_assign);
    let configurable = device.coe.as_ref().is_some_and(|c| c.pdo_config);
    let pool: Vec<&Pdo> = device
        .pdos(direction)
        .iter()
        .filter(|p| assignable || p.sm.is_some())
        .collect();
    let required: Vec<&Pdo> = pool
        .iter()
        .copied()
        .filter(|p| !assignable || p.mandatory)
        .collect();
    let assignment = |pdos: Vec<ChosenPdo>| {
        let mut pdos = pdos;
        pdos.sort_by_key(|p| p.index);
        Assignment {
            assign: direction.assign_object(),
            pdos,
        }
    };
    let as_is = |p: &Pdo| {
        p.image().map(|entries| ChosenPdo {
            index: p.index,
            how: PdoUse::AsIs,
            entries,
        })
    };

    if let Some(set) = fixed_set(&pool, &required, &wanted) {
        return Ok(assignment(set.into_iter().filter_map(as_is).collect()));
    }

    let why = match (configurable, direction) {
        (false, _) => "its PDOs are fixed",
        (true, Direction::Rx) => "none of its RxPDOs that can be assigned is configurable",
        (true, Direction::Tx) => "none of its TxPDOs that can be assigned is configurable",
    };
    let written = if configurable {
        pool.iter().copied().find(|p| {
            !p.fixed
                && required
                    .iter()
                    .all(|r| r.index == p.index || compatible(p, r))
        })
    } else {
        None
    };
    let Some(target) = written else {
        return Err(refusal(device, direction, &pool, &wanted, why));
    };
    let others: Vec<&Pdo> = required
        .iter()
        .copied()
        .filter(|r| r.index != target.index)
        .collect();
    let mut entries = Vec::new();
    for &(index, sub) in &wanted {
        if others.iter().any(|r| r.carries(index, sub)) {
            continue;
        }
        entries.push(mapping_of(device, direction, target.index, index, sub)?);
    }
    let room = device
        .objects
        .get(&target.index)
        .map(|o| o.entries.iter().filter(|e| e.sub > 0).count());
    if let Some(room) = room.filter(|&room| entries.len() > room) {
        return Err(ChoiceError::TooMany {
            device: device.label(),
            pdo: direction.pdo_word(),
            index: target.index,
            count: entries.len(),
            room,
        });
    }
    let mut chosen: Vec<ChosenPdo> = Vec::new();
    for pdo in others {
        match as_is(pdo) {
            Some(c) => chosen.push(c),
            None => {
                return Err(ChoiceError::Unusable {
                    device: device.label(),
                    pdo: direction.pdo_word(),
                    index: pdo.index,
                });
            }
        }
    }
    chosen.push(ChosenPdo {
        index: target.index,
        how: PdoUse::Write,
        entries,
    });
    Ok(assignment(chosen))
}

/// Two PDOs may be assigned together: neither excludes the other.
fn compatible(a: &Pdo, b: &Pdo) -> bool {
    a.index != b.index && !a.excludes.contains(&b.index) && !b.excludes.contains(&a.index)
}

/// The best set of fixed PDOs (rule 1), the required ones included, if one carries `wanted`.
fn fixed_set<'p>(
    pool: &[&'p Pdo],
    required: &[&'p Pdo],
    wanted: &[(u16, u8)],
) -> Option<Vec<&'p Pdo>> {
    // A PDO that is not fixed but must be assigned has no known contents: no fixed set.
    if required.iter().any(|r| !r.fixed || r.image().is_none()) {
        return None;
    }
    let carried_by_required = |&(i, s): &(u16, u8)| required.iter().any(|r| r.carries(i, s));
    let rest: Vec<(u16, u8)> = wanted
        .iter()
        .copied()
        .filter(|w| !carried_by_required(w))
        .collect();
    let candidates: Vec<&Pdo> = pool
        .iter()
        .copied()
        .filter(|p| {
            p.fixed
                && !required.iter().any(|r| r.index == p.index)
                && p.image().is_some()
                && rest.iter().any(|&(i, s)| p.carries(i, s))
                && required.iter().all(|r| compatible(p, r))
        })
        .collect();
    let bytes = |set: &[&Pdo]| -> usize {
        set.iter()
            .flat_map(|p| &p.entries)
            .map(|e| e.bits as usize / 8)
            .sum()
    };
    let valid = |set: &[&Pdo]| -> bool {
        for (a, pa) in set.iter().enumerate() {
            for pb in &set[a + 1..] {
                if !compatible(pa, pb) {
                    return false;
                }
            }
        }
        let mut seen: Vec<(u16, u8)> = Vec::new();
        for e in set
            .iter()
            .flat_map(|p| &p.entries)
            .filter(|e| !e.is_padding())
        {
            if seen.contains(&(e.index, e.sub)) {
                return false;
            }
            seen.push((e.index, e.sub));
        }
        wanted
            .iter()
            .all(|&(i, s)| set.iter().any(|p| p.carries(i, s)))
    };
    let mut budget = SEARCH_BUDGET;
    // Each added PDO must carry a needed object the others do not, so no minimal set has
    // more PDOs than there are objects left to carry.
    for k in 0..=rest.len().min(candidates.len()) {
        let mut best: Option<(usize, Vec<u16>, Vec<&Pdo>)> = None;
        let mut pick: Vec<usize> = (0..k).collect();
        loop {
            if budget == 0 {
                return best.map(|(_, _, set)| set);
            }
            budget -= 1;
            let mut set: Vec<&Pdo> = required.to_vec();
            set.extend(pick.iter().map(|&i| candidates[i]));
            if valid(&set) {
                let mut indices: Vec<u16> = set.iter().map(|p| p.index).collect();
                indices.sort_unstable();
                let score = (bytes(&set), indices);
                if best
                    .as_ref()
                    .is_none_or(|(b, i, _)| score < (*b, i.clone()))
                {
                    best = Some((score.0, score.1, set));
                }
            }
            if !next_combination(&mut pick, candidates.len()) {
                break;
            }
        }
        if let Some((_, _, set)) = best {
            return Some(set);
        }
    }
    None
}

/// Steps `pick` (ascending indices below `n`) to the next combination of its size.
fn next_combination(pick: &mut [usize], n: usize) -> bool {
    let k = pick.len();
    for i in (0..k).rev() {
        if pick[i] < n - k + i {
            pick[i] += 1;
            for j in i + 1..k {
                pick[j] = pick[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

/// The mapping word for one needed object in a written PDO: its size from the dictionary,
/// checked there, or — for a file without a dictionary — from a PDO of the file that maps it.
fn mapping_of(
    device: &Device,
    direction: Direction,
    pdo: u16,
    index: u16,
    sub: u8,
) -> Result<Mapped, ChoiceError> {
    let refuse = |why: String| ChoiceError::NotMappable {
        device: device.label(),
        object: device.words(index, sub),
        pdo: direction.pdo_word(),
        index: pdo,
        why,
    };
    let bits = if device.objects.is_empty() {
        device
            .rx_pdos
            .iter()
            .chain(&device.tx_pdos)
            .flat_map(|p| &p.entries)
            .find(|e| !e.is_padding() && e.index == index && e.sub == sub)
            .map(|e| e.bits)
            .ok_or_else(|| {
                refuse(
                    "the file has no dictionary and no PDO of it maps the object, so its size \
                     is unknown"
                        .to_string(),
                )
            })?
    } else {
        let entry = device
            .entry(index, sub)
            .ok_or_else(|| refuse("its dictionary has no such entry".to_string()))?;
        if !entry.mappable.allows(direction) {
            return Err(refuse(format!(
                "its dictionary does not let it be mapped into an {}",
                direction.pdo_word()
            )));
        }
        entry.bits
    };
    mapped(index, sub, bits).ok_or_else(|| {
        refuse(format!(
            "it has {bits} bits, not whole bytes of at most 255"
        ))
    })
}

/// Rule 3: the first needed object no usable PDO carries, or else the objects that only
/// PDOs excluding each other carry.
fn refusal(
    device: &Device,
    direction: Direction,
    pool: &[&Pdo],
    wanted: &[(u16, u8)],
    why: &'static str,
) -> ChoiceError {
    let usable = |p: &&&Pdo| p.fixed && p.image().is_some();
    match wanted
        .iter()
        .find(|&&(i, s)| !pool.iter().filter(usable).any(|p| p.carries(i, s)))
    {
        Some(&(index, sub)) => ChoiceError::NotCarried {
            device: device.label(),
            object: device.words(index, sub),
            pdo: direction.pdo_word(),
            why,
        },
        None => ChoiceError::Exclusive {
            device: device.label(),
            objects: wanted
                .iter()
                .map(|&(i, s)| device.words(i, s))
                .collect::<Vec<_>>()
                .join(", "),
            pdo: direction.pdo_word(),
            why,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::{
        CONTROLWORD, ERROR_CODE, POSITION_ACTUAL, STATUSWORD, TARGET_POSITION, TARGET_TORQUE,
        TARGET_VELOCITY, offset_of,
    };

    // Vendors' files, which this repository does not hold (their vendors' copyright): read
    // from the directory `HIL_VENDOR_ESI` names, else `shared/data/esi` beside the clone
    // (ethercat/tests/data/vendor-esi.md says where each comes from). Without them these tests say so
    // and check nothing; the synthetic files below and tests/esi.rs run everywhere.
    const ELMO: &str = "Elmo_ECAT_00010420_V11.rev_10420_only.xml";
    const IS620N: &str = "IS620N_v2.6.7-trimmed.xml";
    const EVEREST: &str = "eve-xcr-e_esi-trimmed.xml";

    fn vendor(name: &str) -> Option<EsiFile> {
        let dir = std::env::var_os("HIL_VENDOR_ESI")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/esi")
            });
        let path = dir.join(name);
        if !path.exists() {
            eprintln!(
                "skipped: the vendor's ESI file {} is not here",
                path.display()
            );
            return None;
        }
        Some(EsiFile::read(&path).unwrap_or_else(|e| panic!("{e}")))
    }

    fn m(index: u16, sub: u8, bits: u8) -> Mapped {
        Mapped { index, sub, bits }
    }

    fn pdo_entries(pdo: &Pdo) -> Vec<(u16, u8, u32)> {
        pdo.entries
            .iter()
            .map(|e| (e.index, e.sub, e.bits))
            .collect()
    }

    fn pdo(pdos: &[Pdo], index: u16) -> &Pdo {
        pdos.iter()
            .find(|p| p.index == index)
            .unwrap_or_else(|| panic!("no PDO {index:#06x}"))
    }

    const CST_OUT: [(u16, u8); 2] = [(CONTROLWORD, 0), (TARGET_TORQUE, 0)];
    const CSP_OUT: [(u16, u8); 2] = [(CONTROLWORD, 0), (TARGET_POSITION, 0)];
    const CSV_OUT: [(u16, u8); 2] = [(CONTROLWORD, 0), (TARGET_VELOCITY, 0)];
    const IN: [(u16, u8); 3] = [(STATUSWORD, 0), (ERROR_CODE, 0), (POSITION_ACTUAL, 0)];

    /// Elmo Gold: a dictionary straight under <Profile>, fixed PDOs only for the loop (the
    /// "predefined" 0x1600–0x1606, which exclude each other, and one-object PDOs beside
    /// them), DC optional.
    #[test]
    fn an_elmo_gold_file_reads_as_it_is_written() {
        let Some(file) = vendor(ELMO) else { return };
        assert_eq!(file.vendor, 0x9A);
        let ids: Vec<_> = file.devices.iter().map(|d| d.id).collect();
        assert_eq!(
            ids,
            [0x30924, 0x30925].map(|product| DeviceId {
                vendor: 0x9A,
                product,
                revision: 0x0001_0420
            })
        );
        let d = file.device(0x30924, None).unwrap();
        assert_eq!(d.name, "Gold EtherCAT GCON Drive Rev:0x00010420");
        assert_eq!(d.type_name, "Elmo Drive");
        let coe = d.coe.as_ref().unwrap();
        assert!(coe.sdo_info && coe.pdo_assign && coe.pdo_config && !coe.complete_access);
        assert_eq!(
            coe.init_cmds,
            vec![
                InitCmd {
                    transitions: vec!["PS".into()],
                    index: 0x6060,
                    sub: 0,
                    data: vec![0x08],
                    comment: "Op mode".into(),
                },
                InitCmd {
                    transitions: vec!["PS".into()],
                    index: 0x60C2,
                    sub: 1,
                    data: vec![0x02],
                    comment: "Cycle time".into(),
                },
            ]
        );

        assert_eq!(d.objects.len(), 166);
        let controlword = d.entry(0x6040, 0).unwrap();
        assert_eq!(
            (
                controlword.type_name.as_str(),
                controlword.data_type,
                controlword.bits,
                controlword.access,
                controlword.mappable
            ),
            (
                "UINT",
                Some(DataType::U16),
                16,
                Access::ReadWrite,
                Mappable::Rx
            )
        );
        let position = d.entry(0x6064, 0).unwrap();
        assert_eq!(position.data_type, Some(DataType::I32));
        assert_eq!(
            (position.access, position.mappable),
            (Access::ReadOnly, Mappable::Tx)
        );
        // As the file has it: the error code is marked mappable into RxPDOs, although the
        // drive sends it in TxPDO 0x1A26.
        assert_eq!(d.entry(0x603F, 0).unwrap().mappable, Mappable::Rx);
        let name = d.entry(0x1008, 0).unwrap();
        assert_eq!(name.data_type, Some(DataType::Text(19)));
        assert_eq!(name.default.as_deref(), Some(&b"Elmo Motion Control"[..]));
        // An array: its count, then 30 UINT elements of the array type DT1C12ARR.
        let assign = &d.objects[&0x1C12];
        assert_eq!(assign.type_name, "DT1C12");
        assert_eq!(assign.entries.len(), 31);
        assert_eq!(assign.entries[0].access, Access::ReadWrite);
        assert_eq!(assign.entry(30).unwrap().data_type, Some(DataType::U16));
        assert!(assign.entry(31).is_none());
        let outputs = d.entry(0x60FE, 1).unwrap();
        assert_eq!(
            (outputs.name.as_str(), outputs.bits, outputs.mappable),
            ("Physical outputs", 32, Mappable::Rx)
        );
        assert_eq!(d.entry(0x1600, 0).unwrap().access, Access::ReadOnly);

        assert_eq!((d.rx_pdos.len(), d.tx_pdos.len()), (31, 35));
        let first = pdo(&d.rx_pdos, 0x1600);
        assert!(first.fixed && !first.mandatory);
        assert_eq!(first.sm, Some(2));
        assert_eq!(
            first.excludes,
            vec![0x1601, 0x1602, 0x1603, 0x1604, 0x1605, 0x1606]
        );
        assert_eq!(
            pdo_entries(first),
            vec![(0x607A, 0, 32), (0x60FE, 1, 32), (0x6040, 0, 16)]
        );
        // Padding without a subindex.
        assert_eq!(
            pdo_entries(pdo(&d.rx_pdos, 0x1605)).last(),
            Some(&(0, 0, 8))
        );
        assert!(!pdo(&d.rx_pdos, 0x1607).fixed);
        assert!(pdo(&d.rx_pdos, 0x1607).entries.is_empty());
        assert_eq!(pdo(&d.tx_pdos, 0x1A00).sm, Some(3));
        assert_eq!(pdo_entries(pdo(&d.tx_pdos, 0x1A26)), vec![(0x603F, 0, 16)]);

        assert_eq!(
            d.dc_modes,
            vec![
                DcMode {
                    name: "DC Sync".into(),
                    desc: "DC for synchronization".into(),
                    assign_activate: 0x0300,
                    cycle_time_sync0: Some(0),
                    cycle_time_sync0_factor: Some(1),
                    shift_time_sync0: Some(0),
                },
                DcMode {
                    name: "DC Off".into(),
                    desc: "DC unused".into(),
                    assign_activate: 0,
                    cycle_time_sync0: None,
                    cycle_time_sync0_factor: None,
                    shift_time_sync0: None,
                },
            ]
        );
        assert!(!d.dc_only(), "DC Off is offered");
    }

    /// Inovance IS620N: no SDO information (the file is the only dictionary), flags written
    /// 0/1, the dictionary beside a <ChannelInfo>, configurable 0x1600/0x1A00 beside fixed
    /// 0x1701–0x1705/0x1B01–0x1B04, and SYNC0 the only DC mode.
    #[test]
    fn an_inovance_is620n_file_reads_as_it_is_written() {
        let Some(file) = vendor(IS620N) else { return };
        assert_eq!(file.vendor, 0x0010_0000);
        let d = file.device(0x000C_0108, Some(0x0001_0001)).unwrap();
        assert_eq!(d.name, "IS620N_ECAT_v2.6.7");
        assert_eq!(d.type_name, "IS620N");
        let coe = d.coe.as_ref().unwrap();
        assert!(!coe.sdo_info && coe.pdo_assign && coe.pdo_config && !coe.complete_access);
        assert_eq!(coe.init_cmds.len(), 1);
        assert_eq!(
            (coe.init_cmds[0].index, coe.init_cmds[0].data.as_slice()),
            (0x6060, &[0x08][..])
        );
        assert_eq!(d.objects.len(), 80);
        let target = d.entry(0x6071, 0).unwrap();
        assert_eq!(
            (target.data_type, target.access, target.mappable),
            (Some(DataType::I16), Access::ReadWrite, Mappable::Rx)
        );
        // <DefaultValue> is a number, decimal unless it says #x: "0010" is ten.
        assert_eq!(target.default.as_deref(), Some(&[10, 0][..]));
        assert_eq!(
            d.entry(0x1600, 1).unwrap().default.as_deref(),
            Some(&0x6040_0010u32.to_le_bytes()[..])
        );
        assert_eq!(
            d.entry(0x1008, 0).unwrap().default.as_deref(),
            Some(&b"IS560-ECAT"[..])
        );
        // The object says ro, its type's subitems say rw: the subitems' flags hold.
        assert_eq!(d.entry(0x1C12, 0).unwrap().access, Access::ReadWrite);
        assert_eq!(d.entry(0x1C12, 1).unwrap().data_type, Some(DataType::U16));

        let indices = |pdos: &[Pdo]| pdos.iter().map(|p| p.index).collect::<Vec<_>>();
        assert_eq!(
            indices(&d.rx_pdos),
            [0x1600, 0x1701, 0x1702, 0x1703, 0x1704, 0x1705]
        );
        assert_eq!(
            indices(&d.tx_pdos),
            [0x1A00, 0x1B01, 0x1B02, 0x1B03, 0x1B04]
        );
        let configurable = pdo(&d.rx_pdos, 0x1600);
        assert!(!configurable.fixed);
        assert_eq!(
            pdo_entries(configurable),
            vec![(0x6040, 0, 16), (0x607A, 0, 32), (0x60B8, 0, 16)]
        );
        let default = pdo(&d.rx_pdos, 0x1701);
        assert!(default.fixed);
        assert_eq!(default.sm, Some(2));
        assert_eq!(
            default.excludes,
            vec![0x1600, 0x1702, 0x1703, 0x1704, 0x1705]
        );
        assert_eq!(pdo(&d.tx_pdos, 0x1B01).sm, Some(3));
        assert_eq!(pdo(&d.tx_pdos, 0x1B01).entries.len(), 9);

        assert_eq!(d.dc_modes.len(), 1);
        assert_eq!(d.dc_modes[0].name, "DC");
        assert_eq!(d.dc_modes[0].assign_activate, 0x0300);
        assert!(d.dc_only());
    }

    /// Ingenia Everest XCR-E: identity in decimal, hex in lower case, PdoMapping in lower
    /// case, writes restricted to PRE-OP, every PDO configurable, and a free-run DC mode.
    #[test]
    fn an_ingenia_everest_file_reads_as_it_is_written() {
        let Some(file) = vendor(EVEREST) else { return };
        assert_eq!(file.vendor, 0x29C);
        let d = file.device(46_338_049, None).unwrap();
        assert_eq!(
            d.id,
            DeviceId {
                vendor: 0x29C,
                product: 0x02C3_1001,
                revision: 0x0005_0014
            }
        );
        assert_eq!(d.name, "EVE-XCR-E");
        let coe = d.coe.as_ref().unwrap();
        assert!(coe.sdo_info && coe.pdo_assign && coe.pdo_config && coe.complete_access);
        assert!(coe.init_cmds.is_empty());
        assert_eq!(d.objects.len(), 50);
        assert_eq!(d.entry(0x6040, 0).unwrap().mappable, Mappable::Rx);
        assert_eq!(d.entry(0x6041, 0).unwrap().mappable, Mappable::Tx);
        assert!(d.entry(ERROR_CODE, 0).is_none());
        assert_eq!(d.entry(0x1C12, 0).unwrap().access, Access::ReadWritePreOp);
        assert_eq!(d.entry(0x1600, 15).unwrap().access, Access::ReadWritePreOp);
        // <DefaultData> is the bytes already: the same mapping word IS620N gives as a number.
        assert_eq!(
            d.entry(0x1600, 1).unwrap().default.as_deref(),
            Some(&0x6040_0010u32.to_le_bytes()[..])
        );
        let modes = d.entry(0x6502, 0).unwrap().default.clone().unwrap();
        let modes = u32::from_le_bytes(modes.try_into().unwrap());
        assert_ne!(modes & servo::SUPPORTS_CST, 0, "{modes:#x}");

        assert!(d.rx_pdos.iter().chain(&d.tx_pdos).all(|p| !p.fixed));
        assert_eq!(
            pdo_entries(pdo(&d.rx_pdos, 0x1600)),
            vec![
                (0x6040, 0, 16),
                (0x607A, 0, 32),
                (0x60FF, 0, 32),
                (0x6060, 0, 8)
            ]
        );
        assert_eq!(pdo(&d.tx_pdos, 0x1A01).excludes, vec![0x1A00, 0x1A02]);
        let names: Vec<_> = d
            .dc_modes
            .iter()
            .map(|m| (m.name.as_str(), m.assign_activate))
            .collect();
        assert_eq!(names, [("Synchron", 0), ("DCSync", 0x0300)]);
        assert!(!d.dc_only(), "SM-synchronous is offered");
    }

    fn chosen(a: &Assignment) -> Vec<(u16, PdoUse)> {
        a.pdos.iter().map(|p| (p.index, p.how)).collect()
    }

    /// Elmo's PDOs are fixed: each mode finds the one predefined RxPDO that carries its
    /// command with the least beside it, and the inputs take two PDOs, since the error code
    /// travels in 0x1A26 alone (0x1A00 and 0x1A02 tie at 12 bytes: the lower index).
    #[test]
    fn elmo_gold_runs_a_loop_on_its_fixed_pdos() {
        let Some(file) = vendor(ELMO) else { return };
        for product in [0x30924, 0x30925] {
            let d = file.device(product, None).unwrap();
            let cst = choose_pdos(d, &CST_OUT, &IN).unwrap();
            assert_eq!(cst.outputs.assign, 0x1C12);
            assert_eq!(chosen(&cst.outputs), [(0x1602, PdoUse::AsIs)]);
            assert_eq!(cst.outputs.image(), [m(0x6071, 0, 16), m(0x6040, 0, 16)]);
            assert_eq!(
                offset_of(&cst.outputs.image(), TARGET_TORQUE, 0),
                Some((0, 2))
            );
            assert_eq!(
                offset_of(&cst.outputs.image(), CONTROLWORD, 0),
                Some((2, 2))
            );
            assert_eq!(cst.inputs.assign, 0x1C13);
            assert_eq!(
                chosen(&cst.inputs),
                [(0x1A00, PdoUse::AsIs), (0x1A26, PdoUse::AsIs)]
            );
            let image = cst.inputs.image();
            assert_eq!(
                image,
                [
                    m(0x6064, 0, 32),
                    m(0x60FD, 0, 32),
                    m(0x6041, 0, 16),
                    m(0x603F, 0, 16)
                ]
            );
            assert_eq!(offset_of(&image, POSITION_ACTUAL, 0), Some((0, 4)));
            assert_eq!(offset_of(&image, STATUSWORD, 0), Some((8, 2)));
            assert_eq!(offset_of(&image, ERROR_CODE, 0), Some((10, 2)));

            let csp = choose_pdos(d, &CSP_OUT, &IN).unwrap();
            assert_eq!(csp.outputs.indices(), [0x1600]);
            assert_eq!(
                offset_of(&csp.outputs.image(), TARGET_POSITION, 0),
                Some((0, 4))
            );
            assert_eq!(
                offset_of(&csp.outputs.image(), CONTROLWORD, 0),
                Some((8, 2))
            );
            let csv = choose_pdos(d, &CSV_OUT, &IN).unwrap();
            assert_eq!(csv.outputs.indices(), [0x1601]);
            assert_eq!(csv.outputs.image(), [m(0x60FF, 0, 32), m(0x6040, 0, 16)]);
        }
    }

    /// IS620N: fixed PDOs first, even with bytes the loop does not use (0x1702 for the
    /// torque, 19 bytes), before writing the configurable 0x1600.
    #[test]
    fn is620n_runs_a_loop_on_its_fixed_pdos() {
        let Some(file) = vendor(IS620N) else { return };
        let d = file.device(0x000C_0108, None).unwrap();
        let cst = choose_pdos(d, &CST_OUT, &IN).unwrap();
        assert_eq!(chosen(&cst.outputs), [(0x1702, PdoUse::AsIs)]);
        let out = cst.outputs.image();
        assert_eq!(servo::offset_of(&out, CONTROLWORD, 0), Some((0, 2)));
        assert_eq!(servo::offset_of(&out, TARGET_TORQUE, 0), Some((10, 2)));
        assert_eq!(crate::od::image_bytes(&out), 19);
        assert_eq!(chosen(&cst.inputs), [(0x1B02, PdoUse::AsIs)]);
        let inputs = cst.inputs.image();
        assert_eq!(crate::od::image_bytes(&inputs), 25);
        assert_eq!(offset_of(&inputs, ERROR_CODE, 0), Some((0, 2)));
        assert_eq!(offset_of(&inputs, STATUSWORD, 0), Some((2, 2)));
        assert_eq!(offset_of(&inputs, POSITION_ACTUAL, 0), Some((4, 4)));
        assert_eq!(
            choose_pdos(d, &CSP_OUT, &IN).unwrap().outputs.indices(),
            [0x1701]
        );
        assert_eq!(
            choose_pdos(d, &CSV_OUT, &IN).unwrap().outputs.indices(),
            [0x1703]
        );
    }

    /// Everest's PDOs are all configurable: the first of each direction is written with
    /// exactly what the loop needs, sizes from the dictionary. It has no 0x603F.
    #[test]
    fn everest_runs_a_loop_on_written_pdos() {
        let Some(file) = vendor(EVEREST) else { return };
        let d = file.device(0x02C3_1001, None).unwrap();
        let inputs = [(STATUSWORD, 0), (POSITION_ACTUAL, 0)];
        let cst = choose_pdos(d, &CST_OUT, &inputs).unwrap();
        assert_eq!(
            cst.outputs.pdos,
            vec![ChosenPdo {
                index: 0x1600,
                how: PdoUse::Write,
                entries: vec![m(0x6040, 0, 16), m(0x6071, 0, 16)],
            }]
        );
        assert_eq!(
            cst.inputs.pdos,
            vec![ChosenPdo {
                index: 0x1A00,
                how: PdoUse::Write,
                entries: vec![m(0x6041, 0, 16), m(0x6064, 0, 32)],
            }]
        );
        let csp = choose_pdos(d, &CSP_OUT, &inputs).unwrap();
        assert_eq!(csp.outputs.image(), [m(0x6040, 0, 16), m(0x607A, 0, 32)]);
        let csv = choose_pdos(d, &CSV_OUT, &inputs).unwrap();
        assert_eq!(csv.outputs.image(), [m(0x6040, 0, 16), m(0x60FF, 0, 32)]);
        let refused = choose_pdos(d, &CST_OUT, &IN).unwrap_err().to_string();
        assert_eq!(
            refused,
            "drive 0x29c:0x2c31001 (EVE-XCR-E) cannot map error code 0x603f:00 into TxPDO \
             0x1a00: its dictionary has no such entry"
        );
    }

    // -----------------------------------------------------------------------------------------
    // Small files for the rules.

    fn esi(coe: &str, body: &str) -> String {
        format!(
            r##"<?xml version="1.0"?>
<EtherCATInfo>
  <Vendor><Id>#x9A</Id></Vendor>
  <Descriptions><Devices>
    <Device>
      <Type ProductCode="#x30924" RevisionNo="#x10420">Test</Type>
      <Name LcId="1033">Test drive</Name>
      <Mailbox><CoE {coe}/></Mailbox>
      <Profile><Dictionary>
        <DataTypes>
          <DataType><Name>UINT</Name><BitSize>16</BitSize></DataType>
          <DataType>
            <Name>DT1601</Name><BitSize>48</BitSize>
            <SubItem><SubIdx>0</SubIdx><Name>count</Name><Type>USINT</Type><BitSize>8</BitSize>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags></SubItem>
            <SubItem><SubIdx>1</SubIdx><Name>entry 1</Name><Type>UDINT</Type><BitSize>32</BitSize>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags></SubItem>
            <SubItem><SubIdx>2</SubIdx><Name>entry 2</Name><Type>UDINT</Type><BitSize>32</BitSize>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags></SubItem>
          </DataType>
        </DataTypes>
        <Objects>
          <Object><Index>#x6040</Index><Name>Controlword</Name><Type>UINT</Type><BitSize>16</BitSize>
            <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
          <Object><Index>#x6041</Index><Name>Statusword</Name><Type>UINT</Type><BitSize>16</BitSize>
            <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
          <Object><Index>#x6071</Index><Name>Target torque</Name><Type>INT</Type><BitSize>16</BitSize>
            <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
          <Object><Index>#x60FF</Index><Name>Target velocity</Name><Type>DINT</Type><BitSize>32</BitSize>
            <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
          <Object><Index>#x2000</Index><Name>Vendor's gain</Name><Type>UINT</Type><BitSize>16</BitSize>
            <Flags><Access>rw</Access></Flags></Object>
          <Object><Index>#x1601</Index><Name>RxPDO 2</Name><Type>DT1601</Type><BitSize>48</BitSize></Object>
        </Objects>
      </Dictionary></Profile>
      {body}
    </Device>
  </Devices></Descriptions>
</EtherCATInfo>"##
        )
    }

    fn rx(index: u16, attributes: &str, entries: &[(u16, u8)], excludes: &[u16]) -> String {
        let bits = |i: u16| if i == 0x60FF { 32 } else { 16 };
        let entries: String = entries
            .iter()
            .map(|&(i, s)| {
                format!(
                    "<Entry><Index>#x{i:X}</Index><SubIndex>{s}</SubIndex><BitLen>{}</BitLen></Entry>",
                    bits(i)
                )
            })
            .collect();
        let excludes: String = excludes
            .iter()
            .map(|e| format!("<Exclude>#x{e:X}</Exclude>"))
            .collect();
        format!(
            "<RxPdo {attributes}><Index>#x{index:X}</Index><Name>x</Name>{excludes}{entries}</RxPdo>"
        )
    }

    const FIXED_COE: &str = r#"SdoInfo="true" PdoAssign="true" PdoConfig="false""#;
    const CONFIG_COE: &str = r#"SdoInfo="true" PdoAssign="true" PdoConfig="true""#;

    fn device(text: &str) -> Device {
        let mut file = EsiFile::parse(text, "test.xml").unwrap_or_else(|e| panic!("{e}"));
        file.devices.remove(0)
    }

    #[test]
    fn pdos_that_exclude_each_other_are_not_assigned_together() {
        let pdos = |exclude: &[u16]| {
            [
                rx(0x1600, r#"Fixed="1""#, &[(0x6040, 0)], exclude),
                rx(0x1601, r#"Fixed="1""#, &[(0x6071, 0)], &[]),
                rx(0x1602, r#"Fixed="1""#, &[(0x6071, 0), (0x60FF, 0)], &[]),
            ]
            .concat()
        };
        let d = device(&esi(FIXED_COE, &pdos(&[])));
        let free = choose_pdos(&d, &CST_OUT, &[]).unwrap();
        assert_eq!(free.outputs.indices(), [0x1600, 0x1601], "the fewest bytes");
        assert!(free.inputs.pdos.is_empty());
        let d = device(&esi(FIXED_COE, &pdos(&[0x1601])));
        let excluded = choose_pdos(&d, &CST_OUT, &[]).unwrap();
        assert_eq!(excluded.outputs.indices(), [0x1600, 0x1602]);
        assert_eq!(
            excluded.outputs.image(),
            [m(0x6040, 0, 16), m(0x6071, 0, 16), m(0x60FF, 0, 32)]
        );
    }

    #[test]
    fn fewer_pdos_come_before_fewer_bytes_and_mandatory_ones_always_come() {
        let body = [
            rx(0x1600, r#"Fixed="1""#, &[(0x6040, 0)], &[]),
            rx(0x1601, r#"Fixed="1""#, &[(0x6071, 0)], &[]),
            rx(
                0x1602,
                r#"Fixed="1""#,
                &[(0x60FF, 0), (0x6071, 0), (0x6040, 0)],
                &[],
            ),
        ]
        .concat();
        let d = device(&esi(FIXED_COE, &body));
        assert_eq!(
            choose_pdos(&d, &CST_OUT, &[]).unwrap().outputs.indices(),
            [0x1602]
        );
        let body = [
            rx(0x1600, r#"Fixed="1" Mandatory="1""#, &[(0x60FF, 0)], &[]),
            rx(0x1601, r#"Fixed="1""#, &[(0x6071, 0), (0x6040, 0)], &[]),
        ]
        .concat();
        let d = device(&esi(FIXED_COE, &body));
        let choice = choose_pdos(&d, &CST_OUT, &[]).unwrap();
        assert_eq!(choice.outputs.indices(), [0x1600, 0x1601]);
        assert_eq!(
            offset_of(&choice.outputs.image(), TARGET_TORQUE, 0),
            Some((4, 2))
        );
    }

    #[test]
    fn a_configurable_pdo_is_written_with_exactly_what_the_loop_needs() {
        let body = [
            rx(0x1600, r#"Fixed="1" Sm="2""#, &[(0x6040, 0)], &[]),
            rx(0x1601, r#"Fixed="0""#, &[(0x6040, 0), (0x60FF, 0)], &[]),
        ]
        .concat();
        let d = device(&esi(CONFIG_COE, &body));
        let choice = choose_pdos(&d, &CST_OUT, &[]).unwrap();
        assert_eq!(
            choice.outputs.pdos,
            vec![ChosenPdo {
                index: 0x1601,
                how: PdoUse::Write,
                entries: vec![m(0x6040, 0, 16), m(0x6071, 0, 16)],
            }]
        );
        let refused = |out: &[(u16, u8)]| choose_pdos(&d, out, &[]).unwrap_err().to_string();
        assert_eq!(
            refused(&[(0x6041, 0)]),
            "drive 0x9a:0x30924 (Test drive) cannot map statusword 0x6041:00 into RxPDO 0x1601: \
             its dictionary does not let it be mapped into an RxPDO"
        );
        assert_eq!(
            refused(&[(0x2000, 0)]),
            "drive 0x9a:0x30924 (Test drive) cannot map Vendor's gain 0x2000:00 into RxPDO \
             0x1601: its dictionary does not let it be mapped into an RxPDO"
        );
        assert_eq!(
            refused(&[(0x6072, 0)]),
            "drive 0x9a:0x30924 (Test drive) cannot map drive profile object 0x6072:00 into \
             RxPDO 0x1601: its dictionary has no such entry"
        );
        assert_eq!(
            refused(&[(0x6040, 0), (0x6071, 0), (0x60FF, 0)]),
            "drive 0x9a:0x30924 (Test drive) cannot map 3 objects into RxPDO 0x1601: it has \
             room for 2"
        );
    }

    #[test]
    fn a_drive_with_fixed_pdos_names_what_none_of_them_carries() {
        let body = [
            rx(
                0x1600,
                r#"Fixed="1""#,
                &[(0x6040, 0), (0x60FF, 0)],
                &[0x1601],
            ),
            rx(0x1601, r#"Fixed="1""#, &[(0x6040, 0)], &[0x1600]),
            rx(0x1602, r#"Fixed="0""#, &[], &[]),
        ]
        .concat();
        let d = device(&esi(FIXED_COE, &body));
        assert_eq!(
            choose_pdos(&d, &CST_OUT, &[]).unwrap_err().to_string(),
            "drive 0x9a:0x30924 (Test drive) has no object for target torque 0x6071:00 in any \
             RxPDO, and its PDOs are fixed"
        );
        let body = [
            rx(0x1600, r#"Fixed="1""#, &[(0x6040, 0)], &[0x1601]),
            rx(0x1601, r#"Fixed="1""#, &[(0x6071, 0)], &[]),
        ]
        .concat();
        let d = device(&esi(FIXED_COE, &body));
        assert_eq!(
            choose_pdos(&d, &CST_OUT, &[]).unwrap_err().to_string(),
            "drive 0x9a:0x30924 (Test drive) carries controlword 0x6040:00, target torque \
             0x6071:00 only in RxPDOs that exclude each other or map an object twice, and its \
             PDOs are fixed"
        );
    }

    /// Without PdoAssign the default assignment (the PDOs with an Sm) is the only one.
    #[test]
    fn a_drive_whose_assignment_cannot_be_written_keeps_its_default() {
        let body = [
            rx(
                0x1600,
                r#"Fixed="1" Sm="2""#,
                &[(0x6040, 0), (0x60FF, 0)],
                &[],
            ),
            rx(0x1601, r#"Fixed="1""#, &[(0x6040, 0), (0x6071, 0)], &[]),
        ]
        .concat();
        let d = device(&esi(r#"PdoAssign="0" PdoConfig="0""#, &body));
        assert_eq!(
            choose_pdos(&d, &CSV_OUT, &[]).unwrap().outputs.indices(),
            [0x1600]
        );
        assert!(matches!(
            choose_pdos(&d, &CST_OUT, &[]),
            Err(ChoiceError::NotCarried { .. })
        ));
    }

    /// A file without a dictionary: the size of an object comes from a PDO that maps it.
    #[test]
    fn without_a_dictionary_sizes_come_from_the_files_pdos() {
        let text = r#"<EtherCATInfo><Vendor><Id>7</Id></Vendor><Descriptions><Devices><Device>
            <Type ProductCode="1" RevisionNo="2">t</Type><Name>n</Name>
            <Mailbox><CoE PdoAssign="true" PdoConfig="true"/></Mailbox>
            <RxPdo><Index>#x1600</Index><Entry><Index>#x6071</Index><SubIndex>0</SubIndex><BitLen>16</BitLen></Entry></RxPdo>
            <RxPdo Fixed="0"><Index>#x1601</Index></RxPdo>
            <TxPdo Fixed="1"><Index>#x1A00</Index><Entry><Index>#x6041</Index><SubIndex>0</SubIndex><BitLen>16</BitLen></Entry></TxPdo>
            </Device></Devices></Descriptions></EtherCATInfo>"#;
        let d = device(text);
        assert!(d.objects.is_empty());
        let choice = choose_pdos(&d, &[(0x6071, 0)], &[(0x6041, 0)]).unwrap();
        assert_eq!(
            choice.outputs.indices(),
            [0x1600],
            "Fixed is absent: not fixed"
        );
        assert_eq!(choice.outputs.image(), [m(0x6071, 0, 16)]);
        assert_eq!(choice.outputs.pdos[0].how, PdoUse::Write);
        assert_eq!(chosen(&choice.inputs), [(0x1A00, PdoUse::AsIs)]);
        assert!(
            choose_pdos(&d, &[(0x6040, 0)], &[])
                .unwrap_err()
                .to_string()
                .ends_with("its size is unknown")
        );
    }

    #[test]
    fn a_device_is_found_by_product_and_revision() {
        let two = |rev: &str| {
            format!(
                r##"<Device><Type ProductCode="#x10" RevisionNo="{rev}">t</Type><Name>n</Name></Device>"##
            )
        };
        let text = format!(
            "<EtherCATInfo><Vendor><Id>#x2</Id></Vendor><Descriptions><Devices>{}{}</Devices>\
             </Descriptions></EtherCATInfo>",
            two("#x2"),
            two("#x5")
        );
        let file = EsiFile::parse(&text, "two.xml").unwrap();
        assert_eq!(file.device(0x10, None).unwrap().id.revision, 5);
        assert_eq!(file.device(0x10, Some(2)).unwrap().id.revision, 2);
        assert_eq!(
            file.device(0x10, Some(3)).unwrap_err().to_string(),
            "two.xml describes no device with product code 0x10 and revision 0x3; it has 0x10 \
             rev 0x2, 0x10 rev 0x5"
        );
        assert!(file.devices.iter().all(|d| d.coe.is_none() && !d.dc_only()));
        let d = &file.devices[0];
        assert!(choose_pdos(d, &[], &[]).unwrap().outputs.pdos.is_empty());
        assert_eq!(
            choose_pdos(d, &[(0x6040, 0)], &[]).unwrap_err().to_string(),
            "drive 0x2:0x10 (n) has no object for controlword 0x6040:00 in any RxPDO, and its \
             PDOs are fixed"
        );
    }

    // -----------------------------------------------------------------------------------------
    // Broken files.

    fn error(text: &str) -> String {
        EsiFile::parse(text, "drive.xml").unwrap_err().to_string()
    }

    #[test]
    fn a_broken_file_is_named_with_its_element() {
        assert!(error("<EtherCATInfo>").starts_with("drive.xml: not XML: "));
        assert_eq!(
            error("<Info/>"),
            "drive.xml: the root element is <Info>, not <EtherCATInfo>: not an ESI file"
        );
        assert_eq!(
            error("<EtherCATInfo><Descriptions/></EtherCATInfo>"),
            "drive.xml:1: <EtherCATInfo> has no <Vendor>"
        );
        let with = |device: &str| {
            format!(
                "<EtherCATInfo>\n<Vendor><Id>#x9A</Id></Vendor>\n<Descriptions><Devices>\n\
                 <Device><Type ProductCode=\"#x1\" RevisionNo=\"#x1\">t</Type></Device>\n\
                 <Device>\n{device}\n</Device>\n</Devices></Descriptions></EtherCATInfo>"
            )
        };
        let ty = r##"<Type ProductCode="#x1" RevisionNo="#x2">t</Type>"##;
        assert_eq!(
            error(&with(&format!(
                "{ty}<RxPdo><Index>#x1701</Index><Entry><Index>#x6040</Index><SubIndex>0</SubIndex>\
                 <BitLen>16</BitLen></Entry><Entry><Index>#x6071</Index><SubIndex>0</SubIndex>\
                 <BitLen>16</BitLen></Entry>\n<Entry><SubIndex>0</SubIndex><BitLen>8</BitLen></Entry></RxPdo>"
            ))),
            "drive.xml:7: <Device> 2 <RxPdo> 0x1701: entry 3 has no <Index>"
        );
        assert_eq!(
            error(&with(r##"<Type ProductCode="#xZZ">t</Type>"##)),
            "drive.xml:6: <Device> 2 <Type>: ProductCode \"#xZZ\" is not a 32-bit number"
        );
        assert_eq!(
            error(&with("<Type>t</Type>")),
            "drive.xml:6: <Device> 2 <Type> has no ProductCode"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<Mailbox><CoE PdoConfig=\"yes\"/></Mailbox>"
            ))),
            "drive.xml:6: <Device> 2 <CoE>: PdoConfig \"yes\" is not true, false, 1 or 0"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<TxPdo><Index>#x1A00</Index><Entry><Index>#x6041</Index><SubIndex>0</SubIndex>\
                 <BitLen>-16</BitLen></Entry></TxPdo>"
            ))),
            "drive.xml:6: <Device> 2 <TxPdo> 0x1a00: entry 1: <BitLen> \"-16\" is not a bit length"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<Profile><Dictionary><Objects><Object><Index>#x6040</Index><Type>UINT</Type>\
                 <BitSize>16</BitSize><Flags><Access>rx</Access></Flags></Object></Objects>\
                 </Dictionary></Profile>"
            ))),
            "drive.xml:6: <Device> 2 object 0x6040: <Access> \"rx\" is not ro, rw or wo"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<Profile><Dictionary><DataTypes><DataType><Name>DTA</Name><BaseType>UINT\
                 </BaseType><ArrayInfo><LBound>1</LBound><Elements>4000000000</Elements>\
                 </ArrayInfo></DataType></DataTypes></Dictionary></Profile>"
            ))),
            "drive.xml:6: <Device> 2 <DataType> 1 (DTA): <ArrayInfo> \"4000000000 elements from \
             1\" is not an array within subindices 0 to 255"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<Mailbox><CoE><InitCmd><Transition>PS</Transition><Index>#x6060</Index>\
                 <SubIndex>0</SubIndex><Data>0G</Data></InitCmd></CoE></Mailbox>"
            ))),
            "drive.xml:6: <Device> 2 <CoE> <InitCmd> 1: <Data> \"0G\" is not hex bytes"
        );
        assert_eq!(
            error(&with(&format!(
                "{ty}<Profile><Dictionary><Objects><Object><Index>#x6040</Index><Type>WEIRD</Type>\
                 </Object></Objects></Dictionary></Profile>"
            ))),
            "drive.xml:6: <Device> 2 object 0x6040 has no <BitSize>"
        );
    }

    #[test]
    fn unknown_types_keep_their_name_and_size() {
        let text = r#"<EtherCATInfo><Vendor><Id>1</Id></Vendor><Descriptions><Devices><Device>
            <Type ProductCode="1">t</Type>
            <Profile><ChannelInfo><Profile><Dictionary><Objects>
              <Object><Index>#x2001</Index><Name>speed</Name><Type>REAL</Type><BitSize>32</BitSize>
                <Info><DefaultValue>1.5</DefaultValue></Info></Object>
              <Object><Index>#x2002</Index><Name>odd</Name><Type>INT24</Type><BitSize>24</BitSize>
                <Info><DefaultValue>-2</DefaultValue></Info></Object>
            </Objects></Dictionary></Profile></ChannelInfo></Profile>
            </Device></Devices></Descriptions></EtherCATInfo>"#;
        let d = device(text);
        assert_eq!(d.id.revision, 0);
        let real = d.entry(0x2001, 0).unwrap();
        assert_eq!(
            (real.type_name.as_str(), real.data_type, real.bits),
            ("REAL", None, 32)
        );
        assert_eq!(real.default, None, "not a number this reader reads");
        let odd = d.entry(0x2002, 0).unwrap();
        assert_eq!(odd.data_type, None);
        assert_eq!(odd.default.as_deref(), Some(&[0xFE, 0xFF, 0xFF][..]));
    }

    #[test]
    fn numbers_are_hex_with_a_hash_else_decimal() {
        assert_eq!(number("#x1A00"), Some(0x1A00));
        assert_eq!(number(" #x1a00 "), Some(0x1A00));
        assert_eq!(number("6656"), Some(6656));
        assert_eq!(number("-3"), Some(-3));
        for bad in ["", "#x", "12a", "#x-1", "+1", "1.5", "#x1G"] {
            assert_eq!(number(bad), None, "{bad}");
        }
        assert_eq!(hex_bytes("0800"), Some(vec![8, 0]));
        assert_eq!(hex_bytes("080"), None);
        assert_eq!(basic_type("STRING(10)"), Some(DataType::Text(10)));
        assert_eq!(basic_type("BOOL"), None);
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn small_file() -> String {
            let body = [
                rx(0x1600, r#"Fixed="1" Sm="2""#, &[(0x6040, 0)], &[0x1601]),
                rx(0x1601, r#"Fixed="0""#, &[(0x6071, 0)], &[]),
            ]
            .concat();
            esi(
                CONFIG_COE,
                &format!(
                    "{body}<Dc><OpMode><Name>DC</Name><AssignActivate>#x300</AssignActivate></OpMode></Dc>"
                ),
            )
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(512))]

            /// Whatever a file holds, reading it and choosing from it end in a value or an
            /// error, never a panic.
            #[test]
            fn a_mangled_file_is_an_error_not_a_panic(
                cuts in proptest::collection::vec((0usize..6000, 0usize..40, any::<u8>()), 1..6)
            ) {
                let mut bytes = small_file().into_bytes();
                for (at, len, b) in cuts {
                    let at = at % bytes.len().max(1);
                    let end = (at + len).min(bytes.len());
                    bytes.splice(at..end, [b]);
                }
                let text = String::from_utf8_lossy(&bytes);
                if let Ok(file) = EsiFile::parse(&text, "m.xml") {
                    for d in &file.devices {
                        let _ = choose_pdos(d, &CST_OUT, &IN);
                        let _ = d.dc_only();
                    }
                }
            }

            /// Against every subset of a drive's PDOs: the choice is a valid set with the
            /// fewest PDOs, then the fewest bytes, and there is one whenever a valid set exists.
            #[test]
            fn fixed_pdos_are_chosen_as_the_best_valid_set(
                pdos in proptest::collection::vec(
                    (0u8..32, any::<bool>(), 0u8..64, 0u8..8),
                    1..7,
                ),
                need in 1u8..32,
            ) {
                const OBJECTS: [(u16, u32); 5] =
                    [(0x6040, 16), (0x6071, 16), (0x607A, 32), (0x60FF, 32), (0x6060, 8)];
                let pick = |mask: u8| OBJECTS.iter().enumerate().filter(move |(i, _)| mask & (1 << i) != 0);
                let rx_pdos: Vec<Pdo> = pdos
                    .iter()
                    .enumerate()
                    .map(|(k, &(entries, fixed, excludes, mandatory))| Pdo {
                        index: 0x1600 + k as u16,
                        name: String::new(),
                        fixed,
                        mandatory: mandatory == 0,
                        sm: None,
                        excludes: (0..6)
                            .filter(|j| excludes & (1 << j) != 0 && *j != k)
                            .map(|j| 0x1600 + j as u16)
                            .collect(),
                        entries: pick(entries)
                            .map(|(_, &(index, bits))| PdoEntry {
                                index,
                                sub: 0,
                                bits,
                                name: String::new(),
                                data_type: String::new(),
                            })
                            .collect(),
                    })
                    .collect();
                let needs: Vec<(u16, u8)> = pick(need).map(|(_, &(i, _))| (i, 0)).collect();
                let d = Device {
                    id: DeviceId { vendor: 1, product: 2, revision: 3 },
                    name: "p".into(),
                    type_name: String::new(),
                    coe: Some(Coe { pdo_assign: true, ..Coe::default() }),
                    objects: BTreeMap::new(),
                    rx_pdos,
                    tx_pdos: Vec::new(),
                    dc_modes: Vec::new(),
                };
                let bytes = |set: &[&Pdo]| -> usize {
                    set.iter().flat_map(|p| &p.entries).map(|e| e.bits as usize / 8).sum()
                };
                let valid = |set: &[&Pdo]| {
                    let mut seen = Vec::new();
                    set.iter().all(|p| p.fixed)
                        && d.rx_pdos.iter().filter(|p| p.mandatory).all(|m| set.iter().any(|p| p.index == m.index))
                        && set.iter().enumerate().all(|(a, pa)| set[a + 1..].iter().all(|pb| compatible(pa, pb)))
                        && set.iter().flat_map(|p| &p.entries).all(|e| {
                            let fresh = !seen.contains(&e.index);
                            seen.push(e.index);
                            fresh
                        })
                        && needs.iter().all(|&(i, s)| set.iter().any(|p| p.carries(i, s)))
                };
                let best = (0u32..1 << d.rx_pdos.len())
                    .map(|mask| {
                        d.rx_pdos
                            .iter()
                            .enumerate()
                            .filter(|(k, _)| mask & (1 << k) != 0)
                            .map(|(_, p)| p)
                            .collect::<Vec<_>>()
                    })
                    .filter(|set| valid(set))
                    .map(|set| (set.len(), bytes(&set)))
                    .min();
                match (choose_pdos(&d, &needs, &[]), best) {
                    (Ok(choice), Some(best)) => {
                        let set: Vec<&Pdo> = choice
                            .outputs
                            .indices()
                            .iter()
                            .map(|&i| pdo(&d.rx_pdos, i))
                            .collect();
                        prop_assert!(valid(&set));
                        prop_assert!(choice.outputs.pdos.iter().all(|p| p.how == PdoUse::AsIs));
                        prop_assert_eq!((set.len(), bytes(&set)), best);
                        let image = choice.outputs.image();
                        for &(i, s) in &needs {
                            prop_assert!(offset_of(&image, i, s).is_some());
                        }
                    }
                    (Err(_), None) => {}
                    (got, best) => prop_assert!(false, "{got:?} against {best:?}"),
                }
            }

            #[test]
            fn garbage_is_an_error_not_a_panic(text in ".{0,300}") {
                let _ = EsiFile::parse(&text, "g.xml");
                let _ = EsiFile::parse(&format!("<EtherCATInfo>{text}</EtherCATInfo>"), "g.xml");
            }
        }
    }
}
