#!/usr/bin/env python3
"""Reduce OpenMM's CHARMM36 force field to what DMPC in TIP3P water needs.

Reads charmm36.xml and charmm36/water.xml from an unpacked OpenMM 8.6.1 wheel and writes
charmm36_dmpc_tip3p.xml next to this script: one OpenMM ForceField XML holding

* the atom types used by the residue templates DMPC (charmm36.xml) and TIP3 (charmm36/water.xml),
* those two templates (DMPC's <AllowPatch> lines dropped: no patches are vendored),
* every HarmonicBondForce / HarmonicAngleForce / AmoebaUreyBradleyForce (Urey-Bradley) /
  PeriodicTorsionForce (Proper, Improper) / CustomTorsionForce (Improper) / CMAPTorsionForce entry
  whose type attributes all name a kept type or the wildcard "" (wildcard entries need at least one
  named type kept), in file order, charmm36.xml's entries before water.xml's -- the order OpenMM
  registers them when both files are loaded, which decides which of several matches wins,
* NonbondedForce and LennardJonesForce <Atom> entries of the kept types and NBFixPair entries
  whose two types are both kept (none are, for DMPC + TIP3P).

Attribute values are copied as text, so every number is bit-for-bit the one in the wheel.
Python standard library only:

    python3 reduce_charmm36.py /tmp/omm/openmm/app/data
"""

import hashlib
import pathlib
import sys
import xml.etree.ElementTree as ET

RESIDUES = [("charmm36.xml", "DMPC"), ("charmm36/water.xml", "TIP3")]
OUTPUT = pathlib.Path(__file__).with_name("charmm36_dmpc_tip3p.xml")
TYPE_ATTRS = ["type", "type1", "type2", "type3", "type4", "type5"]


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def entry_types(element):
    return [element.get(a) for a in TYPE_ATTRS if a in element.attrib]


def keeps(element, used):
    """An entry is kept when every type it names is used; wildcards ("") match anything."""
    if any(a.startswith("class") for a in element.attrib):
        raise SystemExit(f"class-based entry not supported by the reduction: {element.attrib}")
    types = entry_types(element)
    named = [t for t in types if t != ""]
    return bool(named) and all(t in used for t in named)


def main():
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    data = pathlib.Path(sys.argv[1])
    roots = {name: ET.parse(data / name).getroot() for name, _ in RESIDUES}

    templates = []
    for name, residue in RESIDUES:
        found = [r for r in roots[name].find("Residues") if r.get("name") == residue]
        if len(found) != 1:
            raise SystemExit(f"{name}: expected one residue {residue}, found {len(found)}")
        template = found[0]
        for patch in template.findall("AllowPatch"):
            template.remove(patch)
        templates.append(template)
    used = {atom.get("type") for t in templates for atom in t.findall("Atom")}

    out = ET.Element("ForceField")
    info = ET.SubElement(out, "Info")
    ET.SubElement(info, "DateGenerated").text = "reduced by engine/md/data/reduce_charmm36.py"
    for name, _ in RESIDUES:
        source = ET.SubElement(info, "Source", Source=f"openmm/app/data/{name}",
                               sha256=sha256(data / name), sourcePackage="openmm",
                               sourcePackageVersion="8.6.1")
        source.text = f"openmm/app/data/{name}"
    for root in roots.values():
        for source in root.find("Info").findall("Source"):
            if "lipid" in source.get("Source") or "water" in source.get("Source"):
                info.append(source)
        for reference in root.find("Info").findall("Reference"):
            if reference.get("forcefield") in ("lipids", "tip3p"):
                info.append(reference)

    atom_types = ET.SubElement(out, "AtomTypes")
    for root in roots.values():
        for t in root.find("AtomTypes"):
            if t.get("name") in used:
                atom_types.append(t)
    if {t.get("name") for t in atom_types} != used:
        raise SystemExit("some template atom types have no <Type>")

    residues = ET.SubElement(out, "Residues")
    for t in templates:
        residues.append(t)

    # Force blocks, in charmm36.xml's order; each block merges the entries of both files.
    blocks = []
    for root in roots.values():
        for block in root:
            if block.tag.endswith("Force") and block.tag not in blocks:
                blocks.append(block.tag)
    counts = {}
    for tag in blocks:
        sources = [root.find(tag) for root in roots.values() if root.find(tag) is not None]
        merged = ET.SubElement(out, tag, dict(sources[0].attrib))
        for other in sources[1:]:
            for key in ("coulomb14scale", "lj14scale", "energy"):
                if key in other.attrib and other.get(key) != merged.get(key):
                    raise SystemExit(f"{tag}: files disagree on {key}")
        maps_needed = set()
        for source in sources:
            for child in source:
                if child.tag in ("UseAttributeFromResidue", "PerTorsionParameter",
                                 "GlobalParameter"):
                    if not any(c.tag == child.tag and c.attrib == child.attrib for c in merged):
                        merged.append(child)
                elif child.tag == "Map":
                    continue  # CMAP maps are kept below only if a torsion needs them
                elif keeps(child, used):
                    merged.append(child)
                    counts[(tag, child.tag)] = counts.get((tag, child.tag), 0) + 1
                    if child.tag == "Torsion" and tag == "CMAPTorsionForce":
                        maps_needed.add(int(child.get("map")))
        if maps_needed:
            raise SystemExit("CMAP torsions apply to the kept types: the reduction does not "
                             "renumber maps")
        if len(merged) == 0 and not merged.attrib:
            out.remove(merged)
    for (tag, child), n in sorted(counts.items()):
        print(f"{tag:24} {child:14} {n:5}")

    ET.indent(out, "  ")
    OUTPUT.write_text(ET.tostring(out, encoding="unicode") + "\n")
    print(f"wrote {OUTPUT} ({OUTPUT.stat().st_size} bytes, sha256 {sha256(OUTPUT)})")


if __name__ == "__main__":
    main()
