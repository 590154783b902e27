//! Reading the OpenMM ForceField XML format into a [`ForceField`].
//!
//! Understood elements (everything else at the top level is refused, so nothing is dropped
//! silently):
//! - `<AtomTypes><Type name class element mass/>`
//! - `<Residues><Residue name [rigidWater]>` with `<Atom name type charge/>`,
//!   `<Bond atomName1 atomName2/>` (or `from`/`to` indices), `<ExternalBond atomName/>` (or
//!   `from`); `<AllowPatch>` is ignored (patches are not applied), `<VirtualSite>` and
//!   `<Constraint>` are refused.
//! - `<HarmonicBondForce><Bond type1 type2 length k/>` (E = ½ k (r − length)²)
//! - `<HarmonicAngleForce><Angle type1 type2 type3 angle k/>` (E = ½ k (θ − angle)²)
//! - `<AmoebaUreyBradleyForce><UreyBradley type1 type2 type3 d k/>`: how charmm36.xml encodes
//!   CHARMM's Urey–Bradley 1-3 springs; OpenMM adds them as harmonic bonds of constant 2k.
//! - `<PeriodicTorsionForce [ordering]>` with `<Proper>` and `<Improper>`
//!   (`type1..4`, `periodicity1.. phase1.. k1..`), `""` the wildcard
//! - `<CustomTorsionForce energy="k*(theta-theta0)^2">` with `<Improper type1..4 k theta0/>`:
//!   CHARMM's harmonic impropers
//! - `<CMAPTorsionForce>`: the torsion patterns are kept so that a system needing them is refused
//! - `<NonbondedForce coulomb14scale lj14scale>` with `<UseAttributeFromResidue name="charge"/>`
//!   and `<Atom type [charge] sigma epsilon/>`
//! - `<LennardJonesForce lj14scale>` with `<Atom type sigma epsilon [sigma14 epsilon14]/>` and
//!   `<NBFixPair type1 type2 sigma epsilon/>` (kept so that a system needing them is refused)
//! - `<Info>`, `<Patches>`, `<Script>`, `<InitializationScript>`: ignored
//!
//! An entry naming an atom type or class the force field does not define is skipped, as OpenMM
//! does (force-field files list parameters for many more types than their templates use).

use std::collections::HashMap;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use super::{
    AngleDef, AtomType, BondDef, CmapDef, ForceField, ForceFieldError, HarmonicImproperDef,
    ImproperOrdering, LennardJonesParams, LennardJonesType, NbfixDef, NonbondedParams,
    NonbondedType, PeriodicTerm, ResidueTemplate, TemplateAtom, TorsionDef, TypeSet,
    UreyBradleyDef,
};

/// A parsed XML element: tag, attributes in document order, children. Text is not kept (the
/// only text content of the format, CMAP maps, is not needed).
#[derive(Debug)]
struct Element {
    tag: String,
    attributes: Vec<(String, String)>,
    children: Vec<Element>,
}

impl Element {
    fn get(&self, key: &str) -> Option<&str> {
        self.attributes
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    fn has(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    fn string(&self, key: &str) -> Result<&str, ForceFieldError> {
        self.get(key).ok_or_else(|| {
            ForceFieldError::Invalid(format!("<{}> lacks attribute {key:?}", self.tag))
        })
    }

    fn number(&self, key: &str) -> Result<f64, ForceFieldError> {
        let text = self.string(key)?;
        text.trim().parse().map_err(|_| {
            ForceFieldError::Invalid(format!(
                "<{}> attribute {key}={text:?} is not a number",
                self.tag
            ))
        })
    }

    fn optional_number(&self, key: &str) -> Result<Option<f64>, ForceFieldError> {
        if self.has(key) {
            self.number(key).map(Some)
        } else {
            Ok(None)
        }
    }

    fn children<'a>(&'a self, tag: &'a str) -> impl Iterator<Item = &'a Element> + 'a {
        self.children.iter().filter(move |c| c.tag == tag)
    }
}

fn start_element(start: &BytesStart, position: u64) -> Result<Element, ForceFieldError> {
    let xml_error = |reason: String| ForceFieldError::Xml { position, reason };
    let tag = String::from_utf8(start.name().as_ref().to_vec())
        .map_err(|e| xml_error(format!("tag name: {e}")))?;
    let mut attributes = Vec::new();
    for attribute in start.attributes() {
        let attribute = attribute.map_err(|e| xml_error(format!("<{tag}>: {e}")))?;
        let key = String::from_utf8(attribute.key.as_ref().to_vec())
            .map_err(|e| xml_error(format!("<{tag}> attribute name: {e}")))?;
        let value = attribute
            .unescape_value()
            .map_err(|e| xml_error(format!("<{tag}> attribute {key}: {e}")))?
            .into_owned();
        attributes.push((key, value));
    }
    Ok(Element {
        tag,
        attributes,
        children: Vec::new(),
    })
}

/// Parses one XML document into its root element.
fn parse_document(text: &str) -> Result<Element, ForceFieldError> {
    let mut reader = Reader::from_str(text);
    let mut stack: Vec<Element> = Vec::new();
    let mut root = None;
    loop {
        let position = reader.buffer_position();
        let event = reader.read_event().map_err(|e| ForceFieldError::Xml {
            position,
            reason: e.to_string(),
        })?;
        let finished = match event {
            Event::Start(start) => {
                stack.push(start_element(&start, position)?);
                None
            }
            Event::Empty(start) => {
                let element = start_element(&start, position)?;
                match stack.last_mut() {
                    Some(parent) => {
                        parent.children.push(element);
                        None
                    }
                    None => Some(element),
                }
            }
            Event::End(_) => {
                let element = stack.pop().ok_or_else(|| ForceFieldError::Xml {
                    position,
                    reason: "closing tag without an opening tag".into(),
                })?;
                match stack.last_mut() {
                    Some(parent) => {
                        parent.children.push(element);
                        None
                    }
                    None => Some(element),
                }
            }
            Event::Eof => {
                return root.ok_or_else(|| ForceFieldError::Xml {
                    position,
                    reason: "no root element".into(),
                });
            }
            _ => None,
        };
        if let Some(element) = finished {
            if root.is_some() {
                return Err(ForceFieldError::Xml {
                    position,
                    reason: "more than one root element".into(),
                });
            }
            root = Some(element);
        }
    }
}

const FORCE_TAGS: [&str; 8] = [
    "HarmonicBondForce",
    "HarmonicAngleForce",
    "AmoebaUreyBradleyForce",
    "PeriodicTorsionForce",
    "CustomTorsionForce",
    "CMAPTorsionForce",
    "NonbondedForce",
    "LennardJonesForce",
];
/// Top-level elements read elsewhere or ignored.
const OTHER_TAGS: [&str; 6] = [
    "Info",
    "Patches",
    "Script",
    "InitializationScript",
    "AtomTypes",
    "Residues",
];

pub(super) fn read_force_field(texts: &[&str]) -> Result<ForceField, ForceFieldError> {
    let roots = texts
        .iter()
        .map(|t| parse_document(t))
        .collect::<Result<Vec<_>, _>>()?;
    let mut ff = ForceField::default();
    for root in &roots {
        if root.tag != "ForceField" {
            return Err(ForceFieldError::Invalid(format!(
                "root element is <{}>, not <ForceField>",
                root.tag
            )));
        }
        for child in &root.children {
            if !FORCE_TAGS.contains(&child.tag.as_str())
                && !OTHER_TAGS.contains(&child.tag.as_str())
            {
                return Err(ForceFieldError::Unsupported(format!(
                    "<{}> is not supported by this reader",
                    child.tag
                )));
            }
        }
    }
    // OpenMM's loadFile order: all atom types, then all templates, then every force in file order.
    for root in &roots {
        for types in root.children("AtomTypes") {
            for t in types.children("Type") {
                read_atom_type(&mut ff, t)?;
            }
        }
    }
    for root in &roots {
        for residues in root.children("Residues") {
            for r in residues.children("Residue") {
                let template = read_template(&ff, r)?;
                if ff.templates.iter().any(|t| t.name == template.name) {
                    return Err(ForceFieldError::Invalid(format!(
                        "residue template {} is defined twice",
                        template.name
                    )));
                }
                ff.templates.push(template);
            }
        }
    }
    for root in &roots {
        for force in &root.children {
            match force.tag.as_str() {
                "HarmonicBondForce" => read_bonds(&mut ff, force)?,
                "HarmonicAngleForce" => read_angles(&mut ff, force)?,
                "AmoebaUreyBradleyForce" => read_urey_bradley(&mut ff, force)?,
                "PeriodicTorsionForce" => read_periodic_torsions(&mut ff, force)?,
                "CustomTorsionForce" => read_custom_torsions(&mut ff, force)?,
                "CMAPTorsionForce" => read_cmap(&mut ff, force)?,
                "NonbondedForce" => read_nonbonded(&mut ff, force)?,
                "LennardJonesForce" => read_lennard_jones(&mut ff, force)?,
                _ => {}
            }
        }
    }
    Ok(ff)
}

fn read_atom_type(ff: &mut ForceField, t: &Element) -> Result<(), ForceFieldError> {
    let name = t.string("name")?.to_string();
    if ff.type_by_name.contains_key(&name) {
        return Err(ForceFieldError::Invalid(format!(
            "atom type {name} is defined twice"
        )));
    }
    let atom_type = AtomType {
        class: t.get("class").unwrap_or("").to_string(),
        element: t.get("element").unwrap_or("").to_string(),
        mass_amu: t.number("mass")?,
        name: name.clone(),
    };
    ff.type_by_name.insert(name, ff.atom_types.len());
    ff.atom_types.push(atom_type);
    Ok(())
}

fn read_template(ff: &ForceField, r: &Element) -> Result<ResidueTemplate, ForceFieldError> {
    let name = r.string("name")?.to_string();
    let invalid = |reason: String| ForceFieldError::Invalid(format!("residue {name}: {reason}"));
    for child in &r.children {
        match child.tag.as_str() {
            "Atom" | "Bond" | "ExternalBond" | "AllowPatch" => {}
            other => {
                return Err(ForceFieldError::Unsupported(format!(
                    "residue template {name}: <{other}> is not supported"
                )));
            }
        }
    }
    let mut atoms = Vec::new();
    let mut index_by_name = HashMap::new();
    for atom in r.children("Atom") {
        let atom_name = atom.string("name")?.to_string();
        let type_name = atom.string("type")?;
        let type_index = *ff
            .type_by_name
            .get(type_name)
            .ok_or_else(|| invalid(format!("atom {atom_name} has undefined type {type_name}")))?;
        if index_by_name
            .insert(atom_name.clone(), atoms.len())
            .is_some()
        {
            return Err(invalid(format!("two atoms are named {atom_name}")));
        }
        atoms.push(TemplateAtom {
            name: atom_name,
            type_index,
            charge_e: atom.optional_number("charge")?,
        });
    }
    let atom_index =
        |e: &Element, name_key: &str, index_key: &str| -> Result<usize, ForceFieldError> {
            if let Some(atom_name) = e.get(name_key) {
                index_by_name
                    .get(atom_name)
                    .copied()
                    .ok_or_else(|| invalid(format!("<{}> names unknown atom {atom_name}", e.tag)))
            } else {
                let index = e.number(index_key)?;
                if index < 0.0 || index.fract() != 0.0 || index as usize >= atoms.len() {
                    return Err(invalid(format!("<{}> index {index} out of range", e.tag)));
                }
                Ok(index as usize)
            }
        };
    let mut bonds = Vec::new();
    for bond in r.children("Bond") {
        let a = atom_index(bond, "atomName1", "from")?;
        let b = atom_index(bond, "atomName2", "to")?;
        if a == b {
            return Err(invalid("a bond joins an atom to itself".into()));
        }
        bonds.push([a.min(b), a.max(b)]);
    }
    let mut external_bonds = vec![0u32; atoms.len()];
    for bond in r.children("ExternalBond") {
        external_bonds[atom_index(bond, "atomName", "from")?] += 1;
    }
    let rigid_water = match r.get("rigidWater") {
        None => true,
        Some(v) => v.eq_ignore_ascii_case("true"),
    };
    Ok(ResidueTemplate {
        name,
        atoms,
        bonds,
        external_bonds,
        rigid_water,
    })
}

/// The types of position `suffix` of an entry (`type1`/`class1`, or `type`/`class` for a
/// one-atom entry); `None` when it names an undefined type or class, which makes OpenMM skip the
/// entry.
fn type_set(
    ff: &ForceField,
    e: &Element,
    suffix: &str,
) -> Result<Option<TypeSet>, ForceFieldError> {
    let type_key = format!("type{suffix}");
    let class_key = format!("class{suffix}");
    match (e.get(&type_key), e.get(&class_key)) {
        (Some(_), Some(_)) => Err(ForceFieldError::Invalid(format!(
            "<{}> gives both {type_key} and {class_key}",
            e.tag
        ))),
        (Some(""), None) | (None, Some("")) => Ok(Some(TypeSet::Any)),
        (Some(name), None) => Ok(ff.type_by_name.get(name).map(|&t| TypeSet::Types(vec![t]))),
        (None, Some(class)) => {
            let types: Vec<usize> = (0..ff.atom_types.len())
                .filter(|&t| ff.atom_types[t].class == class)
                .collect();
            Ok((!types.is_empty()).then_some(TypeSet::Types(types)))
        }
        (None, None) => Ok(None),
    }
}

fn type_sets<const N: usize>(
    ff: &ForceField,
    e: &Element,
) -> Result<Option<[TypeSet; N]>, ForceFieldError> {
    let mut sets = Vec::with_capacity(N);
    for i in 1..=N {
        let suffix = if N == 1 { String::new() } else { i.to_string() };
        match type_set(ff, e, &suffix)? {
            Some(set) => sets.push(set),
            None => return Ok(None),
        }
    }
    Ok(Some(sets.try_into().expect("N type sets")))
}

fn read_bonds(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    for e in force.children("Bond") {
        if let Some(types) = type_sets::<2>(ff, e)? {
            let def = BondDef {
                types,
                length_nm: e.number("length")?,
                k: e.number("k")?,
            };
            ff.bonds.push(def);
        }
    }
    Ok(())
}

fn read_angles(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    for e in force.children("Angle") {
        if let Some(types) = type_sets::<3>(ff, e)? {
            let def = AngleDef {
                types,
                angle_rad: e.number("angle")?,
                k: e.number("k")?,
            };
            ff.angles.push(def);
        }
    }
    Ok(())
}

fn read_urey_bradley(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    for e in force.children("UreyBradley") {
        // OpenMM compares Urey-Bradley types by name, so the wildcard matches nothing.
        if let Some(types) = type_sets::<3>(ff, e)? {
            if types.iter().any(TypeSet::is_wildcard) {
                continue;
            }
            let def = UreyBradleyDef {
                types,
                d_nm: e.number("d")?,
                k: e.number("k")?,
            };
            ff.urey_bradley.push(def);
        }
    }
    Ok(())
}

fn ordering(
    force: &Element,
    default: ImproperOrdering,
) -> Result<ImproperOrdering, ForceFieldError> {
    match force.get("ordering") {
        None => Ok(default),
        Some("default") => Ok(ImproperOrdering::Default),
        Some("charmm") => Ok(ImproperOrdering::Charmm),
        Some(other) => Err(ForceFieldError::Unsupported(format!(
            "<{}> improper ordering {other:?} (only \"default\" and \"charmm\")",
            force.tag
        ))),
    }
}

fn periodic_terms(e: &Element) -> Result<Vec<PeriodicTerm>, ForceFieldError> {
    let mut terms = Vec::new();
    let mut index = 1;
    while e.has(&format!("phase{index}")) {
        let periodicity = e.number(&format!("periodicity{index}"))?;
        if periodicity < 0.0 || periodicity.fract() != 0.0 {
            return Err(ForceFieldError::Invalid(format!(
                "<{}> periodicity{index} = {periodicity} is not a whole number",
                e.tag
            )));
        }
        terms.push(PeriodicTerm {
            periodicity: periodicity as u32,
            phase_rad: e.number(&format!("phase{index}"))?,
            k: e.number(&format!("k{index}"))?,
        });
        index += 1;
    }
    Ok(terms)
}

fn read_periodic_torsions(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    let improper_ordering = ordering(force, ImproperOrdering::Default)?;
    for e in force.children("Proper") {
        if let Some(types) = type_sets::<4>(ff, e)? {
            let def = TorsionDef {
                types,
                terms: periodic_terms(e)?,
                ordering: ImproperOrdering::Default,
            };
            ff.propers.push(def);
        }
    }
    for e in force.children("Improper") {
        if let Some(types) = type_sets::<4>(ff, e)? {
            let def = TorsionDef {
                types,
                terms: periodic_terms(e)?,
                ordering: improper_ordering,
            };
            ff.periodic_impropers.push(def);
        }
    }
    Ok(())
}

fn read_custom_torsions(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    let energy: String = force
        .string("energy")?
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect();
    if energy != "k*(theta-theta0)^2" {
        return Err(ForceFieldError::Unsupported(format!(
            "CustomTorsionForce energy {energy:?} (only CHARMM's k*(theta-theta0)^2)"
        )));
    }
    let parameters: Vec<&str> = force
        .children("PerTorsionParameter")
        .map(|p| p.string("name"))
        .collect::<Result<_, _>>()?;
    let mut sorted = parameters.clone();
    sorted.sort_unstable();
    if sorted != ["k", "theta0"] || force.children("GlobalParameter").next().is_some() {
        return Err(ForceFieldError::Unsupported(format!(
            "CustomTorsionForce parameters {parameters:?} (only per-torsion k and theta0)"
        )));
    }
    if force.children("Proper").next().is_some() {
        return Err(ForceFieldError::Unsupported(
            "<Proper> in a CustomTorsionForce".into(),
        ));
    }
    // OpenMM's CustomTorsion entries default to the CHARMM ordering.
    let improper_ordering = ordering(force, ImproperOrdering::Charmm)?;
    for e in force.children("Improper") {
        if let Some(types) = type_sets::<4>(ff, e)? {
            let def = HarmonicImproperDef {
                types,
                k: e.number("k")?,
                theta0_rad: e.number("theta0")?,
                ordering: improper_ordering,
            };
            ff.harmonic_impropers.push(def);
        }
    }
    Ok(())
}

fn read_cmap(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    for e in force.children("Torsion") {
        if let Some(types) = type_sets::<5>(ff, e)? {
            ff.cmap.push(CmapDef { types });
        }
    }
    Ok(())
}

const SCALE_TOLERANCE: f64 = 1e-5;

fn read_nonbonded(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    let coulomb14scale = force.number("coulomb14scale")?;
    let lj14scale = force.number("lj14scale")?;
    let from_residue: Vec<&str> = force
        .children("UseAttributeFromResidue")
        .map(|u| u.string("name"))
        .collect::<Result<_, _>>()?;
    if let Some(other) = from_residue.iter().find(|&&n| n != "charge") {
        return Err(ForceFieldError::Unsupported(format!(
            "<UseAttributeFromResidue name={other:?}> (only charge)"
        )));
    }
    let charge_from_residue = !from_residue.is_empty();
    let params = ff.nonbonded.get_or_insert_with(|| NonbondedParams {
        coulomb14scale,
        lj14scale,
        charge_from_residue,
        per_type: HashMap::new(),
    });
    if (params.coulomb14scale - coulomb14scale).abs() > SCALE_TOLERANCE
        || (params.lj14scale - lj14scale).abs() > SCALE_TOLERANCE
    {
        return Err(ForceFieldError::Invalid(
            "NonbondedForce blocks with different 1-4 scales".into(),
        ));
    }
    if params.charge_from_residue != charge_from_residue {
        return Err(ForceFieldError::Unsupported(
            "NonbondedForce blocks that disagree on UseAttributeFromResidue".into(),
        ));
    }
    let mut entries = Vec::new();
    for e in force.children("Atom") {
        if charge_from_residue && e.has("charge") {
            return Err(ForceFieldError::Invalid(format!(
                "NonbondedForce <Atom {}> gives a charge although charges come from residues",
                e.get("type").or(e.get("class")).unwrap_or("?")
            )));
        }
        let charge_e = if charge_from_residue {
            None
        } else {
            Some(e.number("charge")?)
        };
        if let Some([types]) = type_sets::<1>(ff, e)? {
            let entry = NonbondedType {
                charge_e,
                sigma_nm: e.number("sigma")?,
                epsilon_kj: e.number("epsilon")?,
            };
            entries.push((types, entry));
        }
    }
    let n_types = ff.atom_types.len();
    let params = ff.nonbonded.as_mut().expect("inserted above");
    for (types, entry) in entries {
        for t in expand(&types, n_types) {
            params.per_type.insert(t, entry);
        }
    }
    Ok(())
}

fn expand(types: &TypeSet, n_types: usize) -> Vec<usize> {
    match types {
        TypeSet::Any => (0..n_types).collect(),
        TypeSet::Types(types) => types.clone(),
    }
}

fn read_lennard_jones(ff: &mut ForceField, force: &Element) -> Result<(), ForceFieldError> {
    let lj14scale = force.number("lj14scale")?;
    let mut entries = Vec::new();
    for e in force.children("Atom") {
        if let Some([types]) = type_sets::<1>(ff, e)? {
            let sigma_nm = e.number("sigma")?;
            let epsilon_kj = e.number("epsilon")?;
            let entry = LennardJonesType {
                sigma_nm,
                epsilon_kj,
                sigma14_nm: e.optional_number("sigma14")?.unwrap_or(sigma_nm),
                epsilon14_kj: e.optional_number("epsilon14")?.unwrap_or(epsilon_kj),
            };
            entries.push((types, entry));
        }
    }
    let mut nbfix = Vec::new();
    for e in force.children("NBFixPair") {
        if let Some(types) = type_sets::<2>(ff, e)? {
            e.number("sigma")?;
            e.number("epsilon")?;
            nbfix.push(NbfixDef { types });
        }
    }
    let n_types = ff.atom_types.len();
    let params = ff.lennard_jones.get_or_insert_with(|| LennardJonesParams {
        lj14scale,
        per_type: HashMap::new(),
        nbfix: Vec::new(),
    });
    if (params.lj14scale - lj14scale).abs() > SCALE_TOLERANCE {
        return Err(ForceFieldError::Invalid(
            "LennardJonesForce blocks with different 1-4 scales".into(),
        ));
    }
    for (types, entry) in entries {
        for t in expand(&types, n_types) {
            params.per_type.insert(t, entry);
        }
    }
    params.nbfix.extend(nbfix);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_types_templates_and_wildcards() {
        let ff = read_force_field(&[r#"<ForceField>
  <AtomTypes>
    <Type class="OT" element="O" mass="15.9994" name="OT"/>
    <Type class="HT" element="H" mass="1.008" name="HT"/>
  </AtomTypes>
  <Residues>
    <Residue name="TIP3">
      <Atom charge="-0.834" name="OH2" type="OT"/>
      <Atom charge="0.417" name="H1" type="HT"/>
      <Atom charge="0.417" name="H2" type="HT"/>
      <Bond atomName1="OH2" atomName2="H1"/>
      <Bond atomName1="OH2" atomName2="H2"/>
    </Residue>
  </Residues>
  <HarmonicBondForce>
    <Bond k="1.0" length="0.1" type1="HT" type2="OT"/>
    <Bond k="1.0" length="0.1" type1="HT" type2="UNKNOWN"/>
  </HarmonicBondForce>
  <PeriodicTorsionForce>
    <Proper k1="1" k2="2" periodicity1="1" periodicity2="3" phase1="0" phase2="3.14" type1="" type2="OT" type3="HT" type4=""/>
  </PeriodicTorsionForce>
</ForceField>"#])
        .unwrap();
        assert_eq!(ff.atom_types.len(), 2);
        let water = &ff.templates[0];
        assert_eq!(water.bonds, vec![[0, 1], [0, 2]]);
        assert_eq!(water.atoms[0].charge_e, Some(-0.834));
        assert_eq!(
            ff.bonds.len(),
            1,
            "the entry naming an unknown type is skipped"
        );
        assert_eq!(ff.propers[0].terms.len(), 2);
        assert!(ff.propers[0].has_wildcard());
    }

    #[test]
    fn refuses_unknown_forces_and_bad_xml() {
        let err = read_force_field(&["<ForceField><GBSAOBCForce/></ForceField>"]).unwrap_err();
        assert!(matches!(err, ForceFieldError::Unsupported(_)), "{err}");
        let err = read_force_field(&["<ForceField><AtomTypes></ForceField>"]).unwrap_err();
        assert!(matches!(err, ForceFieldError::Xml { .. }), "{err}");
    }
}
