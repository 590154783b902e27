<ForceField>
  <Info>
    <DateGenerated>reduced by engine/md/data/reduce_charmm36.py</DateGenerated>
    <Source Source="openmm/app/data/charmm36.xml" sha256="c5eeb1f030bc7e7bb1e88e7432f762ec1b909858691ffd36dbb81731874931ea" sourcePackage="openmm" sourcePackageVersion="8.6.1">openmm/app/data/charmm36.xml</Source>
    <Source Source="openmm/app/data/charmm36/water.xml" sha256="0e748275a96ebe960c08443c9f571a7bcc6f164a48ebc1608d408ef9e54850d7" sourcePackage="openmm" sourcePackageVersion="8.6.1">openmm/app/data/charmm36/water.xml</Source>
    <Source Source="toppar/top_all36_lipid.rtf" md5hash="b43aeb66267253daa0ba8f68d3c7fec1" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/top_all36_lipid.rtf</Source>
    <Source Source="toppar/par_all36_lipid.prm" md5hash="b37aa4431b621dcfc7a0da35898e2395" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/par_all36_lipid.prm</Source>
    <Source Source="toppar/stream/carb/toppar_all36_carb_glycolipid.str" md5hash="4e7697e71c9dfd9a3cd34db10b679d50" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/carb/toppar_all36_carb_glycolipid.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_bacterial.str" md5hash="858ba08f0b1c674fb017e8bc5918ab81" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_bacterial.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_cardiolipin.str" md5hash="942a36e297126f87280855a8a091b01a" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_cardiolipin.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_cholesterol.str" md5hash="ddc85d9a8b2bb87ae224f62d3c838460" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_cholesterol.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_detergent.str" md5hash="a973536fb042c41db4096e4293af8b96" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_detergent.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_inositol.str" md5hash="78c8ec8b2e4f959b9aa1959e35d6ac21" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_inositol.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_llo.str" md5hash="8c4cd25e5ceb28d4a3b5eef9613ef255" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_llo.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_miscellaneous.str" md5hash="d3d8495da55ab4eb729a9abcaad225bc" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_miscellaneous.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_prot.str" md5hash="957f481e67dfca9367caf5abcbe7787f" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_prot.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_sphingo.str" md5hash="ebc75b3de6b1ab9d4eeb339dc8eca1fc" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_sphingo.str</Source>
    <Source Source="toppar/stream/lipid/toppar_all36_lipid_yeast.str" md5hash="6c3ce757527f3edc9ce6c613b7169b67" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/stream/lipid/toppar_all36_lipid_yeast.str</Source>
    <Reference Reference="Jeffery B. Klauda, Richard M. Venable, J. Alfredo Freites, Joseph W. O'Connor, Douglas J. Tobias, Carlos Mondragon-Ramirez, Igor Vorobyov, Alexander D. MacKerell, Jr. and Richard W. Pastor &quot;Update of the CHARMM All-Atom Additive Force Field for Lipids: Validation on Six Lipid Types&quot; J. Phys. Chem. B 2010, 114, 7830-7843" forcefield="lipids">Jeffery B. Klauda, Richard M. Venable, J. Alfredo Freites, Joseph W. O'Connor, Douglas J. Tobias, Carlos Mondragon-Ramirez, Igor Vorobyov, Alexander D. MacKerell, Jr. and Richard W. Pastor "Update of the CHARMM All-Atom Additive Force Field for Lipids: Validation on Six Lipid Types" J. Phys. Chem. B 2010, 114, 7830-7843</Reference>
    <Reference Reference="['Jeffery B. Klauda, Viviana Monje, Taehoon Kim, and Wonpil Im. &quot;Improving the CHARMM Force Field for Polyunsaturated Fatty Acid Chains&quot; J. Phys. Chem. B. 2012 ASAP http://dx.doi.org/10.1021/jp304056p']" forcefield="lipids" type="PUFA modifications">['Jeffery B. Klauda, Viviana Monje, Taehoon Kim, and Wonpil Im. "Improving the CHARMM Force Field for Polyunsaturated Fatty Acid Chains" J. Phys. Chem. B. 2012 ASAP http://dx.doi.org/10.1021/jp304056p']</Reference>
    <Reference Reference="['Sundaralingan, M., Ann. N.Y. Acad. Sci. USA, 195:324-355, 1972']" forcefield="lipids" type="atom nomenclature">['Sundaralingan, M., Ann. N.Y. Acad. Sci. USA, 195:324-355, 1972']</Reference>
    <Reference Reference="['Lim, J.B. and Klauda, J.B. Branching at the Iso- and Anteiso- Positions in Complex Chlamydia Membranes: A Molecular Dynamics Study. Biochimica et Biophysica Acta (BBA) - Biomembranes 1808:323-331 (2011).', 'Pandit, K.R. and Klauda, J.B. Membrane models of E. coli containing cyclic moieties in the aliphatic lipid chain. Biochimica et Biophysica Acta (BBA) - Biomembranes 1818:1205-1210 (2012).']" forcefield="lipids" type="bacterial">['Lim, J.B. and Klauda, J.B. Branching at the Iso- and Anteiso- Positions in Complex Chlamydia Membranes: A Molecular Dynamics Study. Biochimica et Biophysica Acta (BBA) - Biomembranes 1808:323-331 (2011).', 'Pandit, K.R. and Klauda, J.B. Membrane models of E. coli containing cyclic moieties in the aliphatic lipid chain. Biochimica et Biophysica Acta (BBA) - Biomembranes 1818:1205-1210 (2012).']</Reference>
    <Reference Reference="['Lim, J.B., Rogaski, B. and Klauda, J.B.. &quot;Update of the Cholesterol Force Field Parameters in CHARMM&quot; 116: 203-210 (2012).', 'Suits, F., Pitman, M., MacKerell, A.D., Jr., Feller, S.E. &quot;Molecular Level Organization of Saturated and Polyunsaturated Fatty Acids in a Phosphatidylcholine Bilayer Containing Cholesterol&quot; Biochemistry, 43(49): 15318-28, 2004']" forcefield="lipids" type="cholesterol">['Lim, J.B., Rogaski, B. and Klauda, J.B.. "Update of the Cholesterol Force Field Parameters in CHARMM" 116: 203-210 (2012).', 'Suits, F., Pitman, M., MacKerell, A.D., Jr., Feller, S.E. "Molecular Level Organization of Saturated and Polyunsaturated Fatty Acids in a Phosphatidylcholine Bilayer Containing Cholesterol" Biochemistry, 43(49): 15318-28, 2004']</Reference>
    <Reference Reference="['Venable, R.M., B. Rogaski, H. Rui, A.D. MacKerell, Jr., R.W. Pastor, and J.B. Klauda. An Experimentally Validated All-atom Force Field for Sphingomyelin. In prep. (2013).']" forcefield="lipids" type="sphingomyelin">['Venable, R.M., B. Rogaski, H. Rui, A.D. MacKerell, Jr., R.W. Pastor, and J.B. Klauda. An Experimentally Validated All-atom Force Field for Sphingomyelin. In prep. (2013).']</Reference>
    <Source Source="toppar/toppar_water_ions.str" md5hash="f59e96950d55df9ca4f9b2d1486d7f4f" sourcePackage="charmm36" sourcePackageVersion="toppar_c36_aug15.tgz">toppar/toppar_water_ions.str</Source>
    <Reference Reference="W.L. Jorgensen; J.Chandrasekhar; J.D. Madura; R.W. Impey; M.L. Klein; &quot;Comparison of simple potential functions for simulating liquid water&quot;, J. Chem. Phys. 79 926-935 (1983)." forcefield="tip3p">W.L. Jorgensen; J.Chandrasekhar; J.D. Madura; R.W. Impey; M.L. Klein; "Comparison of simple potential functions for simulating liquid water", J. Chem. Phys. 79 926-935 (1983).</Reference>
  </Info>
  <AtomTypes>
    <Type class="HL" element="H" mass="1.008" name="HL" />
    <Type class="HAL1" element="H" mass="1.008" name="HAL1" />
    <Type class="HAL2" element="H" mass="1.008" name="HAL2" />
    <Type class="HAL3" element="H" mass="1.008" name="HAL3" />
    <Type class="CL" element="C" mass="12.011" name="CL" />
    <Type class="CTL1" element="C" mass="12.011" name="CTL1" />
    <Type class="CTL2" element="C" mass="12.011" name="CTL2" />
    <Type class="CTL3" element="C" mass="12.011" name="CTL3" />
    <Type class="CTL5" element="C" mass="12.011" name="CTL5" />
    <Type class="NTL" element="N" mass="14.007" name="NTL" />
    <Type class="OBL" element="O" mass="15.9994" name="OBL" />
    <Type class="OSL" element="O" mass="15.9994" name="OSL" />
    <Type class="O2L" element="O" mass="15.9994" name="O2L" />
    <Type class="OSLP" element="O" mass="15.9994" name="OSLP" />
    <Type class="PL" element="P" mass="30.974" name="PL" />
    <Type class="HT" element="H" mass="1.008" name="HT" />
    <Type class="OT" element="O" mass="15.9994" name="OT" />
  </AtomTypes>
  <Residues>
    <Residue name="DMPC">
      <Atom charge="-0.6" name="N" type="NTL" />
      <Atom charge="-0.35" name="C13" type="CTL5" />
      <Atom charge="0.25" name="H13A" type="HL" />
      <Atom charge="0.25" name="H13B" type="HL" />
      <Atom charge="0.25" name="H13C" type="HL" />
      <Atom charge="-0.35" name="C14" type="CTL5" />
      <Atom charge="0.25" name="H14A" type="HL" />
      <Atom charge="0.25" name="H14B" type="HL" />
      <Atom charge="0.25" name="H14C" type="HL" />
      <Atom charge="-0.35" name="C15" type="CTL5" />
      <Atom charge="0.25" name="H15A" type="HL" />
      <Atom charge="0.25" name="H15B" type="HL" />
      <Atom charge="0.25" name="H15C" type="HL" />
      <Atom charge="-0.1" name="C12" type="CTL2" />
      <Atom charge="0.25" name="H12A" type="HL" />
      <Atom charge="0.25" name="H12B" type="HL" />
      <Atom charge="-0.08" name="C11" type="CTL2" />
      <Atom charge="0.09" name="H11A" type="HAL2" />
      <Atom charge="0.09" name="H11B" type="HAL2" />
      <Atom charge="1.5" name="P" type="PL" />
      <Atom charge="-0.78" name="O13" type="O2L" />
      <Atom charge="-0.78" name="O14" type="O2L" />
      <Atom charge="-0.57" name="O11" type="OSLP" />
      <Atom charge="-0.57" name="O12" type="OSLP" />
      <Atom charge="-0.08" name="C1" type="CTL2" />
      <Atom charge="0.09" name="HA" type="HAL2" />
      <Atom charge="0.09" name="HB" type="HAL2" />
      <Atom charge="0.17" name="C2" type="CTL1" />
      <Atom charge="0.09" name="HS" type="HAL1" />
      <Atom charge="-0.49" name="O21" type="OSL" />
      <Atom charge="0.9" name="C21" type="CL" />
      <Atom charge="-0.63" name="O22" type="OBL" />
      <Atom charge="-0.22" name="C22" type="CTL2" />
      <Atom charge="0.09" name="H2R" type="HAL2" />
      <Atom charge="0.09" name="H2S" type="HAL2" />
      <Atom charge="0.08" name="C3" type="CTL2" />
      <Atom charge="0.09" name="HX" type="HAL2" />
      <Atom charge="0.09" name="HY" type="HAL2" />
      <Atom charge="-0.49" name="O31" type="OSL" />
      <Atom charge="0.9" name="C31" type="CL" />
      <Atom charge="-0.63" name="O32" type="OBL" />
      <Atom charge="-0.22" name="C32" type="CTL2" />
      <Atom charge="0.09" name="H2X" type="HAL2" />
      <Atom charge="0.09" name="H2Y" type="HAL2" />
      <Atom charge="-0.18" name="C23" type="CTL2" />
      <Atom charge="0.09" name="H3R" type="HAL2" />
      <Atom charge="0.09" name="H3S" type="HAL2" />
      <Atom charge="-0.18" name="C24" type="CTL2" />
      <Atom charge="0.09" name="H4R" type="HAL2" />
      <Atom charge="0.09" name="H4S" type="HAL2" />
      <Atom charge="-0.18" name="C25" type="CTL2" />
      <Atom charge="0.09" name="H5R" type="HAL2" />
      <Atom charge="0.09" name="H5S" type="HAL2" />
      <Atom charge="-0.18" name="C26" type="CTL2" />
      <Atom charge="0.09" name="H6R" type="HAL2" />
      <Atom charge="0.09" name="H6S" type="HAL2" />
      <Atom charge="-0.18" name="C27" type="CTL2" />
      <Atom charge="0.09" name="H7R" type="HAL2" />
      <Atom charge="0.09" name="H7S" type="HAL2" />
      <Atom charge="-0.18" name="C28" type="CTL2" />
      <Atom charge="0.09" name="H8R" type="HAL2" />
      <Atom charge="0.09" name="H8S" type="HAL2" />
      <Atom charge="-0.18" name="C29" type="CTL2" />
      <Atom charge="0.09" name="H9R" type="HAL2" />
      <Atom charge="0.09" name="H9S" type="HAL2" />
      <Atom charge="-0.18" name="C210" type="CTL2" />
      <Atom charge="0.09" name="H10R" type="HAL2" />
      <Atom charge="0.09" name="H10S" type="HAL2" />
      <Atom charge="-0.18" name="C211" type="CTL2" />
      <Atom charge="0.09" name="H11R" type="HAL2" />
      <Atom charge="0.09" name="H11S" type="HAL2" />
      <Atom charge="-0.18" name="C212" type="CTL2" />
      <Atom charge="0.09" name="H12R" type="HAL2" />
      <Atom charge="0.09" name="H12S" type="HAL2" />
      <Atom charge="-0.18" name="C213" type="CTL2" />
      <Atom charge="0.09" name="H13R" type="HAL2" />
      <Atom charge="0.09" name="H13S" type="HAL2" />
      <Atom charge="-0.27" name="C214" type="CTL3" />
      <Atom charge="0.09" name="H14R" type="HAL3" />
      <Atom charge="0.09" name="H14S" type="HAL3" />
      <Atom charge="0.09" name="H14T" type="HAL3" />
      <Atom charge="-0.18" name="C33" type="CTL2" />
      <Atom charge="0.09" name="H3X" type="HAL2" />
      <Atom charge="0.09" name="H3Y" type="HAL2" />
      <Atom charge="-0.18" name="C34" type="CTL2" />
      <Atom charge="0.09" name="H4X" type="HAL2" />
      <Atom charge="0.09" name="H4Y" type="HAL2" />
      <Atom charge="-0.18" name="C35" type="CTL2" />
      <Atom charge="0.09" name="H5X" type="HAL2" />
      <Atom charge="0.09" name="H5Y" type="HAL2" />
      <Atom charge="-0.18" name="C36" type="CTL2" />
      <Atom charge="0.09" name="H6X" type="HAL2" />
      <Atom charge="0.09" name="H6Y" type="HAL2" />
      <Atom charge="-0.18" name="C37" type="CTL2" />
      <Atom charge="0.09" name="H7X" type="HAL2" />
      <Atom charge="0.09" name="H7Y" type="HAL2" />
      <Atom charge="-0.18" name="C38" type="CTL2" />
      <Atom charge="0.09" name="H8X" type="HAL2" />
      <Atom charge="0.09" name="H8Y" type="HAL2" />
      <Atom charge="-0.18" name="C39" type="CTL2" />
      <Atom charge="0.09" name="H9X" type="HAL2" />
      <Atom charge="0.09" name="H9Y" type="HAL2" />
      <Atom charge="-0.18" name="C310" type="CTL2" />
      <Atom charge="0.09" name="H10X" type="HAL2" />
      <Atom charge="0.09" name="H10Y" type="HAL2" />
      <Atom charge="-0.18" name="C311" type="CTL2" />
      <Atom charge="0.09" name="H11X" type="HAL2" />
      <Atom charge="0.09" name="H11Y" type="HAL2" />
      <Atom charge="-0.18" name="C312" type="CTL2" />
      <Atom charge="0.09" name="H12X" type="HAL2" />
      <Atom charge="0.09" name="H12Y" type="HAL2" />
      <Atom charge="-0.18" name="C313" type="CTL2" />
      <Atom charge="0.09" name="H13X" type="HAL2" />
      <Atom charge="0.09" name="H13Y" type="HAL2" />
      <Atom charge="-0.27" name="C314" type="CTL3" />
      <Atom charge="0.09" name="H14X" type="HAL3" />
      <Atom charge="0.09" name="H14Y" type="HAL3" />
      <Atom charge="0.09" name="H14Z" type="HAL3" />
      <Bond atomName1="N" atomName2="C13" />
      <Bond atomName1="N" atomName2="C14" />
      <Bond atomName1="N" atomName2="C15" />
      <Bond atomName1="C13" atomName2="H13A" />
      <Bond atomName1="C13" atomName2="H13B" />
      <Bond atomName1="C13" atomName2="H13C" />
      <Bond atomName1="C14" atomName2="H14A" />
      <Bond atomName1="C14" atomName2="H14B" />
      <Bond atomName1="C14" atomName2="H14C" />
      <Bond atomName1="C15" atomName2="H15A" />
      <Bond atomName1="C15" atomName2="H15B" />
      <Bond atomName1="C15" atomName2="H15C" />
      <Bond atomName1="N" atomName2="C12" />
      <Bond atomName1="C12" atomName2="H12A" />
      <Bond atomName1="C12" atomName2="H12B" />
      <Bond atomName1="C12" atomName2="C11" />
      <Bond atomName1="C11" atomName2="H11A" />
      <Bond atomName1="C11" atomName2="H11B" />
      <Bond atomName1="C11" atomName2="O12" />
      <Bond atomName1="O12" atomName2="P" />
      <Bond atomName1="P" atomName2="O11" />
      <Bond atomName1="P" atomName2="O13" />
      <Bond atomName1="P" atomName2="O14" />
      <Bond atomName1="C1" atomName2="HA" />
      <Bond atomName1="C1" atomName2="HB" />
      <Bond atomName1="C1" atomName2="C2" />
      <Bond atomName1="C1" atomName2="O11" />
      <Bond atomName1="C2" atomName2="HS" />
      <Bond atomName1="C2" atomName2="C3" />
      <Bond atomName1="C2" atomName2="O21" />
      <Bond atomName1="C3" atomName2="HX" />
      <Bond atomName1="C3" atomName2="HY" />
      <Bond atomName1="C3" atomName2="O31" />
      <Bond atomName1="O21" atomName2="C21" />
      <Bond atomName1="C21" atomName2="C22" />
      <Bond atomName1="C21" atomName2="O22" />
      <Bond atomName1="C22" atomName2="H2R" />
      <Bond atomName1="C22" atomName2="H2S" />
      <Bond atomName1="C22" atomName2="C23" />
      <Bond atomName1="C23" atomName2="H3R" />
      <Bond atomName1="C23" atomName2="H3S" />
      <Bond atomName1="C23" atomName2="C24" />
      <Bond atomName1="C24" atomName2="H4R" />
      <Bond atomName1="C24" atomName2="H4S" />
      <Bond atomName1="C24" atomName2="C25" />
      <Bond atomName1="C25" atomName2="H5R" />
      <Bond atomName1="C25" atomName2="H5S" />
      <Bond atomName1="C25" atomName2="C26" />
      <Bond atomName1="C26" atomName2="H6R" />
      <Bond atomName1="C26" atomName2="H6S" />
      <Bond atomName1="C26" atomName2="C27" />
      <Bond atomName1="C27" atomName2="H7R" />
      <Bond atomName1="C27" atomName2="H7S" />
      <Bond atomName1="C27" atomName2="C28" />
      <Bond atomName1="C28" atomName2="H8R" />
      <Bond atomName1="C28" atomName2="H8S" />
      <Bond atomName1="C28" atomName2="C29" />
      <Bond atomName1="C29" atomName2="H9R" />
      <Bond atomName1="C29" atomName2="H9S" />
      <Bond atomName1="C29" atomName2="C210" />
      <Bond atomName1="C210" atomName2="H10R" />
      <Bond atomName1="C210" atomName2="H10S" />
      <Bond atomName1="C210" atomName2="C211" />
      <Bond atomName1="C211" atomName2="H11R" />
      <Bond atomName1="C211" atomName2="H11S" />
      <Bond atomName1="C211" atomName2="C212" />
      <Bond atomName1="C212" atomName2="H12R" />
      <Bond atomName1="C212" atomName2="H12S" />
      <Bond atomName1="C212" atomName2="C213" />
      <Bond atomName1="C213" atomName2="H13R" />
      <Bond atomName1="C213" atomName2="H13S" />
      <Bond atomName1="C213" atomName2="C214" />
      <Bond atomName1="C214" atomName2="H14R" />
      <Bond atomName1="C214" atomName2="H14S" />
      <Bond atomName1="C214" atomName2="H14T" />
      <Bond atomName1="O31" atomName2="C31" />
      <Bond atomName1="C31" atomName2="C32" />
      <Bond atomName1="C31" atomName2="O32" />
      <Bond atomName1="C32" atomName2="H2X" />
      <Bond atomName1="C32" atomName2="H2Y" />
      <Bond atomName1="C32" atomName2="C33" />
      <Bond atomName1="C33" atomName2="H3X" />
      <Bond atomName1="C33" atomName2="H3Y" />
      <Bond atomName1="C33" atomName2="C34" />
      <Bond atomName1="C34" atomName2="H4X" />
      <Bond atomName1="C34" atomName2="H4Y" />
      <Bond atomName1="C34" atomName2="C35" />
      <Bond atomName1="C35" atomName2="H5X" />
      <Bond atomName1="C35" atomName2="H5Y" />
      <Bond atomName1="C35" atomName2="C36" />
      <Bond atomName1="C36" atomName2="H6X" />
      <Bond atomName1="C36" atomName2="H6Y" />
      <Bond atomName1="C36" atomName2="C37" />
      <Bond atomName1="C37" atomName2="H7X" />
      <Bond atomName1="C37" atomName2="H7Y" />
      <Bond atomName1="C37" atomName2="C38" />
      <Bond atomName1="C38" atomName2="H8X" />
      <Bond atomName1="C38" atomName2="H8Y" />
      <Bond atomName1="C38" atomName2="C39" />
      <Bond atomName1="C39" atomName2="H9X" />
      <Bond atomName1="C39" atomName2="H9Y" />
      <Bond atomName1="C39" atomName2="C310" />
      <Bond atomName1="C310" atomName2="H10X" />
      <Bond atomName1="C310" atomName2="H10Y" />
      <Bond atomName1="C310" atomName2="C311" />
      <Bond atomName1="C311" atomName2="H11X" />
      <Bond atomName1="C311" atomName2="H11Y" />
      <Bond atomName1="C311" atomName2="C312" />
      <Bond atomName1="C312" atomName2="H12X" />
      <Bond atomName1="C312" atomName2="H12Y" />
      <Bond atomName1="C312" atomName2="C313" />
      <Bond atomName1="C313" atomName2="H13X" />
      <Bond atomName1="C313" atomName2="H13Y" />
      <Bond atomName1="C313" atomName2="C314" />
      <Bond atomName1="C314" atomName2="H14X" />
      <Bond atomName1="C314" atomName2="H14Y" />
      <Bond atomName1="C314" atomName2="H14Z" />
    </Residue>
    <Residue name="TIP3">
      <Atom charge="-0.834" name="OH2" type="OT" />
      <Atom charge="0.417" name="H1" type="HT" />
      <Atom charge="0.417" name="H2" type="HT" />
      <Bond atomName1="OH2" atomName2="H1" />
      <Bond atomName1="OH2" atomName2="H2" />
    </Residue>
  </Residues>
  <HarmonicBondForce>
    <Bond k="167359.99999999997" length="0.1522" type1="CTL3" type2="CL" />
    <Bond k="167359.99999999997" length="0.1522" type1="CTL2" type2="CL" />
    <Bond k="167359.99999999997" length="0.1522" type1="CTL1" type2="CL" />
    <Bond k="627599.9999999999" length="0.122" type1="OBL" type2="CL" />
    <Bond k="125519.99999999997" length="0.13340000000000002" type1="OSL" type2="CL" />
    <Bond k="125519.99999999997" length="0.13340000000000002" type1="OSLP" type2="CL" />
    <Bond k="258571.19999999995" length="0.1111" type1="CTL1" type2="HAL1" />
    <Bond k="258571.19999999995" length="0.1111" type1="CTL2" type2="HAL2" />
    <Bond k="269449.6" length="0.1111" type1="CTL3" type2="HAL3" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL3" type2="OSL" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL2" type2="OSL" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL1" type2="OSL" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL3" type2="OSLP" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL2" type2="OSLP" />
    <Bond k="284511.99999999994" length="0.143" type1="CTL1" type2="OSLP" />
    <Bond k="225935.99999999997" length="0.16000000000000003" type1="OSL" type2="PL" />
    <Bond k="225935.99999999997" length="0.16000000000000003" type1="OSLP" type2="PL" />
    <Bond k="485343.9999999999" length="0.148" type1="O2L" type2="PL" />
    <Bond k="179911.99999999997" length="0.15100000000000002" type1="NTL" type2="CTL2" />
    <Bond k="179911.99999999997" length="0.15100000000000002" type1="NTL" type2="CTL5" />
    <Bond k="251039.99999999994" length="0.10800000000000001" type1="CTL5" type2="HL" />
    <Bond k="251039.99999999994" length="0.10800000000000001" type1="CTL2" type2="HL" />
    <Bond k="186187.99999999997" length="0.15000000000000002" type1="CTL1" type2="CTL1" />
    <Bond k="186187.99999999997" length="0.15380000000000002" type1="CTL1" type2="CTL2" />
    <Bond k="186187.99999999997" length="0.15380000000000002" type1="CTL1" type2="CTL3" />
    <Bond k="186187.99999999997" length="0.15300000000000002" type1="CTL2" type2="CTL2" />
    <Bond k="186187.99999999997" length="0.15280000000000002" type1="CTL2" type2="CTL3" />
    <Bond k="186187.99999999997" length="0.15300000000000002" type1="CTL3" type2="CTL3" />
    <Bond k="0.0" length="0.15139000000000002" type1="HT" type2="HT" />
    <Bond k="376559.99999999994" length="0.09572000000000001" type1="HT" type2="OT" />
  </HarmonicBondForce>
  <HarmonicAngleForce>
    <Angle angle="2.181661564992912" k="585.76" type1="OBL" type2="CL" type3="CTL3" />
    <Angle angle="2.181661564992912" k="585.76" type1="OBL" type2="CL" type3="CTL2" />
    <Angle angle="2.181661564992912" k="585.76" type1="OBL" type2="CL" type3="CTL1" />
    <Angle angle="2.197369528260861" k="753.12" type1="OSL" type2="CL" type3="OBL" />
    <Angle angle="1.9128808601857852" k="334.72" type1="CL" type2="OSL" type3="CTL1" />
    <Angle angle="1.9128808601857852" k="334.72" type1="CL" type2="OSL" type3="CTL2" />
    <Angle angle="1.9128808601857852" k="334.72" type1="CL" type2="OSL" type3="CTL3" />
    <Angle angle="1.911135530933791" k="276.144" type1="HAL2" type2="CTL2" type3="CL" />
    <Angle angle="1.911135530933791" k="276.144" type1="HAL3" type2="CTL3" type3="CL" />
    <Angle angle="1.8849555921538759" k="435.136" type1="CTL2" type2="CTL2" type3="CL" />
    <Angle angle="1.8849555921538759" k="435.136" type1="CTL3" type2="CTL2" type3="CL" />
    <Angle angle="1.9024088846738192" k="460.24" type1="OSL" type2="CL" type3="CTL3" />
    <Angle angle="1.9024088846738192" k="460.24" type1="OSL" type2="CL" type3="CTL2" />
    <Angle angle="1.9024088846738192" k="460.24" type1="OSL" type2="CL" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL1" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL1" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL1" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL2" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL2" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSL" type2="CTL2" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL1" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL1" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL1" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL2" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL2" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="633.4576000000001" type1="OSLP" type2="CTL2" type3="CTL3" />
    <Angle angle="1.9024088846738192" k="297.064" type1="HAL2" type2="CTL2" type3="HAL2" />
    <Angle angle="1.8919369091618534" k="297.064" type1="HAL3" type2="CTL3" type3="HAL3" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL1" type2="CTL1" type3="OSL" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL2" type2="CTL2" type3="OSL" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL3" type2="CTL3" type3="OSL" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL1" type2="CTL1" type3="OSLP" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL2" type2="CTL2" type3="OSLP" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="HAL3" type2="CTL3" type3="OSLP" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL1" type2="OSL" type3="PL" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL2" type2="OSL" type3="PL" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL3" type2="OSL" type3="PL" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL1" type2="OSLP" type3="PL" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL2" type2="OSLP" type3="PL" />
    <Angle angle="2.0943951023931953" k="167.36" type1="CTL3" type2="OSLP" type3="PL" />
    <Angle angle="1.8203784098300857" k="669.44" type1="OSL" type2="PL" type3="OSL" />
    <Angle angle="1.9477874452256716" k="827.5952000000001" type1="OSL" type2="PL" type3="O2L" />
    <Angle angle="1.8203784098300857" k="669.44" type1="OSLP" type2="PL" type3="OSLP" />
    <Angle angle="1.9477874452256716" k="827.5952000000001" type1="OSLP" type2="PL" type3="O2L" />
    <Angle angle="2.0943951023931953" k="1004.1600000000001" type1="O2L" type2="PL" type3="O2L" />
    <Angle angle="1.911135530933791" k="334.72" type1="NTL" type2="CTL2" type3="HL" />
    <Angle angle="1.911135530933791" k="334.72" type1="NTL" type2="CTL5" type3="HL" />
    <Angle angle="1.911135530933791" k="200.832" type1="HL" type2="CTL2" type3="HL" />
    <Angle angle="1.911135530933791" k="200.832" type1="HL" type2="CTL5" type3="HL" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="CTL2" type2="NTL" type3="CTL2" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="CTL5" type2="NTL" type3="CTL2" />
    <Angle angle="1.911135530933791" k="502.08000000000004" type1="CTL5" type2="NTL" type3="CTL5" />
    <Angle angle="1.9216075064457567" k="279.74224" type1="HL" type2="CTL2" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="279.74224" type1="HL" type2="CTL2" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="288.696" type1="HAL1" type2="CTL1" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="288.696" type1="HAL1" type2="CTL1" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="288.696" type1="HAL1" type2="CTL1" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="221.752" type1="HAL2" type2="CTL2" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="221.752" type1="HAL2" type2="CTL2" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="289.5328" type1="HAL2" type2="CTL2" type3="CTL3" />
    <Angle angle="1.9216075064457567" k="279.74224" type1="HAL3" type2="CTL3" type3="CTL1" />
    <Angle angle="1.9216075064457567" k="289.5328" type1="HAL3" type2="CTL3" type3="CTL2" />
    <Angle angle="1.9216075064457567" k="313.8" type1="HAL3" type2="CTL3" type3="CTL3" />
    <Angle angle="2.007128639793479" k="566.5136" type1="NTL" type2="CTL2" type3="CTL2" />
    <Angle angle="2.007128639793479" k="566.5136" type1="NTL" type2="CTL2" type3="CTL3" />
    <Angle angle="1.9373154697137058" k="446.43280000000004" type1="CTL1" type2="CTL1" type3="CTL1" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL1" type2="CTL1" type3="CTL2" />
    <Angle angle="1.8936822384138476" k="446.43280000000004" type1="CTL1" type2="CTL1" type3="CTL3" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL1" type2="CTL2" type3="CTL1" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL1" type2="CTL2" type3="CTL2" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL1" type2="CTL2" type3="CTL3" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL2" type2="CTL1" type3="CTL2" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL2" type2="CTL1" type3="CTL3" />
    <Angle angle="1.9826940302655582" k="488.2728" type1="CTL2" type2="CTL2" type3="CTL2" />
    <Angle angle="2.007128639793479" k="485.344" type1="CTL2" type2="CTL2" type3="CTL3" />
    <Angle angle="1.980948701013564" k="488.2728" type1="CTL3" type2="CTL1" type3="CTL3" />
    <Angle angle="1.8849555921538759" k="435.136" type1="CTL1" type2="CTL2" type3="CL" />
    <Angle angle="1.8242181341844732" k="460.24" type1="HT" type2="OT" type3="HT" />
  </HarmonicAngleForce>
  <AmoebaUreyBradleyForce>
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="OBL" type2="CL" type3="CTL3" />
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="CTL3" type2="CL" type3="OBL" />
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="OBL" type2="CL" type3="CTL2" />
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="CTL2" type2="CL" type3="OBL" />
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="OBL" type2="CL" type3="CTL1" />
    <UreyBradley d="0.24420000000000003" k="8368.0" type1="CTL1" type2="CL" type3="OBL" />
    <UreyBradley d="0.22576000000000002" k="66944.0" type1="OSL" type2="CL" type3="OBL" />
    <UreyBradley d="0.22576000000000002" k="66944.0" type1="OBL" type2="CL" type3="OSL" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CL" type2="OSL" type3="CTL1" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CTL1" type2="OSL" type3="CL" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CL" type2="OSL" type3="CTL2" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CTL2" type2="OSL" type3="CL" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CL" type2="OSL" type3="CTL3" />
    <UreyBradley d="0.22651" k="12552.000000000002" type1="CTL3" type2="OSL" type3="CL" />
    <UreyBradley d="0.2163" k="12552.000000000002" type1="HAL2" type2="CTL2" type3="CL" />
    <UreyBradley d="0.2163" k="12552.000000000002" type1="CL" type2="CTL2" type3="HAL2" />
    <UreyBradley d="0.2163" k="12552.000000000002" type1="HAL3" type2="CTL3" type3="CL" />
    <UreyBradley d="0.2163" k="12552.000000000002" type1="CL" type2="CTL3" type3="HAL3" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="OSL" type2="CL" type3="CTL3" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="CTL3" type2="CL" type3="OSL" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="OSL" type2="CL" type3="CTL2" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="CTL2" type2="CL" type3="OSL" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="OSL" type2="CL" type3="CTL1" />
    <UreyBradley d="0.23260000000000003" k="8368.0" type1="CTL1" type2="CL" type3="OSL" />
    <UreyBradley d="0.18020000000000003" k="2259.36" type1="HAL2" type2="CTL2" type3="HAL2" />
    <UreyBradley d="0.18020000000000003" k="2259.36" type1="HAL3" type2="CTL3" type3="HAL3" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL1" type2="OSL" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSL" type3="CTL1" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL2" type2="OSL" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSL" type3="CTL2" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL3" type2="OSL" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSL" type3="CTL3" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL1" type2="OSLP" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSLP" type3="CTL1" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL2" type2="OSLP" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSLP" type3="CTL2" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="CTL3" type2="OSLP" type3="PL" />
    <UreyBradley d="0.233" k="14644.000000000002" type1="PL" type2="OSLP" type3="CTL3" />
    <UreyBradley d="0.213" k="11296.800000000001" type1="NTL" type2="CTL2" type3="HL" />
    <UreyBradley d="0.213" k="11296.800000000001" type1="HL" type2="CTL2" type3="NTL" />
    <UreyBradley d="0.213" k="11296.800000000001" type1="NTL" type2="CTL5" type3="HL" />
    <UreyBradley d="0.213" k="11296.800000000001" type1="HL" type2="CTL5" type3="NTL" />
    <UreyBradley d="0.1767" k="11715.2" type1="HL" type2="CTL2" type3="HL" />
    <UreyBradley d="0.1767" k="11715.2" type1="HL" type2="CTL5" type3="HL" />
    <UreyBradley d="0.24660000000000004" k="10878.400000000001" type1="CTL2" type2="NTL" type3="CTL2" />
    <UreyBradley d="0.24660000000000004" k="10878.400000000001" type1="CTL5" type2="NTL" type3="CTL2" />
    <UreyBradley d="0.24660000000000004" k="10878.400000000001" type1="CTL2" type2="NTL" type3="CTL5" />
    <UreyBradley d="0.24660000000000004" k="10878.400000000001" type1="CTL5" type2="NTL" type3="CTL5" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HL" type2="CTL2" type3="CTL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL2" type2="CTL2" type3="HL" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HL" type2="CTL2" type3="CTL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL3" type2="CTL2" type3="HL" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL1" type2="CTL1" type3="CTL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL1" type2="CTL1" type3="HAL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL1" type2="CTL1" type3="CTL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL2" type2="CTL1" type3="HAL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL1" type2="CTL1" type3="CTL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL3" type2="CTL1" type3="HAL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL2" type2="CTL2" type3="CTL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL1" type2="CTL2" type3="HAL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL2" type2="CTL2" type3="CTL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL2" type2="CTL2" type3="HAL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL2" type2="CTL2" type3="CTL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL3" type2="CTL2" type3="HAL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL3" type2="CTL3" type3="CTL1" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL1" type2="CTL3" type3="HAL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL3" type2="CTL3" type3="CTL2" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL2" type2="CTL3" type3="HAL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="HAL3" type2="CTL3" type3="CTL3" />
    <UreyBradley d="0.21789999999999998" k="9426.552000000001" type1="CTL3" type2="CTL3" type3="HAL3" />
    <UreyBradley d="0.2561" k="3347.2000000000003" type1="CTL1" type2="CTL1" type3="CTL1" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL1" type2="CTL1" type3="CTL2" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL2" type2="CTL1" type3="CTL1" />
    <UreyBradley d="0.2561" k="3347.2000000000003" type1="CTL1" type2="CTL1" type3="CTL3" />
    <UreyBradley d="0.2561" k="3347.2000000000003" type1="CTL3" type2="CTL1" type3="CTL1" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL1" type2="CTL2" type3="CTL1" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL1" type2="CTL2" type3="CTL2" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL2" type2="CTL2" type3="CTL1" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL1" type2="CTL2" type3="CTL3" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL3" type2="CTL2" type3="CTL1" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL2" type2="CTL1" type3="CTL2" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL2" type2="CTL1" type3="CTL3" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL3" type2="CTL1" type3="CTL2" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL2" type2="CTL2" type3="CTL2" />
    <UreyBradley d="0.2561" k="3347.2000000000003" type1="CTL2" type2="CTL2" type3="CTL3" />
    <UreyBradley d="0.2561" k="3347.2000000000003" type1="CTL3" type2="CTL2" type3="CTL2" />
    <UreyBradley d="0.2561" k="4669.344" type1="CTL3" type2="CTL1" type3="CTL3" />
  </AmoebaUreyBradleyForce>
  <PeriodicTorsionForce>
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OBL" type2="CL" type3="CTL2" type4="HAL2" />
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OBL" type2="CL" type3="CTL3" type4="HAL3" />
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OSL" type2="CL" type3="CTL2" type4="HAL2" />
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OSL" type2="CL" type3="CTL3" type4="HAL3" />
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OSLP" type2="CL" type3="CTL2" type4="HAL2" />
    <Proper k1="0.0" periodicity1="6" phase1="3.141592653589793" type1="OSLP" type2="CL" type3="CTL3" type4="HAL3" />
    <Proper k1="4.03756" k2="16.1084" periodicity1="1" periodicity2="2" phase1="3.141592653589793" phase2="3.141592653589793" type1="OBL" type2="CL" type3="OSL" type4="CTL1" />
    <Proper k1="4.03756" k2="16.1084" periodicity1="1" periodicity2="2" phase1="3.141592653589793" phase2="3.141592653589793" type1="OBL" type2="CL" type3="OSL" type4="CTL2" />
    <Proper k1="4.03756" k2="16.1084" periodicity1="1" periodicity2="2" phase1="3.141592653589793" phase2="3.141592653589793" type1="OBL" type2="CL" type3="OSL" type4="CTL3" />
    <Proper k1="8.5772" periodicity1="2" phase1="3.141592653589793" type1="" type2="CL" type3="OSL" type4="" />
    <Proper k1="0.20920000000000002" periodicity1="6" phase1="3.141592653589793" type1="" type2="CTL2" type3="CL" type4="" />
    <Proper k1="0.20920000000000002" periodicity1="6" phase1="3.141592653589793" type1="" type2="CTL3" type3="CL" type4="" />
    <Proper k1="1.702888" k2="1.008344" periodicity1="2" periodicity2="1" phase1="0.0" phase2="3.141592653589793" type1="PL" type2="OSLP" type3="CTL2" type4="CTL1" />
    <Proper k1="1.702888" k2="1.008344" periodicity1="2" periodicity2="1" phase1="0.0" phase2="3.141592653589793" type1="PL" type2="OSLP" type3="CTL2" type4="CTL2" />
    <Proper k1="5.0208" k2="0.41840000000000005" k3="0.41840000000000005" periodicity1="1" periodicity2="2" periodicity3="3" phase1="3.141592653589793" phase2="3.141592653589793" phase3="3.141592653589793" type1="OSL" type2="PL" type3="OSL" type4="CTL1" />
    <Proper k1="5.0208" k2="0.41840000000000005" k3="0.41840000000000005" periodicity1="1" periodicity2="2" periodicity3="3" phase1="3.141592653589793" phase2="3.141592653589793" phase3="3.141592653589793" type1="OSLP" type2="PL" type3="OSLP" type4="CTL1" />
    <Proper k1="5.0208" k2="0.41840000000000005" k3="0.41840000000000005" periodicity1="1" periodicity2="2" periodicity3="3" phase1="3.141592653589793" phase2="3.141592653589793" phase3="3.141592653589793" type1="OSLP" type2="PL" type3="OSLP" type4="CTL2" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSLP" type4="CTL2" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSL" type4="CTL2" />
    <Proper k1="5.0208" k2="0.41840000000000005" k3="0.41840000000000005" periodicity1="1" periodicity2="2" periodicity3="3" phase1="3.141592653589793" phase2="3.141592653589793" phase3="3.141592653589793" type1="OSLP" type2="PL" type3="OSLP" type4="CTL3" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSLP" type4="CTL1" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSL" type4="CTL1" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSLP" type4="CTL3" />
    <Proper k1="0.41840000000000005" periodicity1="3" phase1="0.0" type1="O2L" type2="PL" type3="OSL" type4="CTL3" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL1" type3="OSL" type4="" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL2" type3="OSL" type4="" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL3" type3="OSL" type4="" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL1" type3="OSLP" type4="" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL2" type3="OSLP" type4="" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="" type2="CTL3" type3="OSLP" type4="" />
    <Proper k1="-0.6276" k2="2.2175200000000004" periodicity1="1" periodicity2="2" phase1="3.141592653589793" phase2="3.141592653589793" type1="CTL1" type2="CTL2" type3="CL" type4="OSL" />
    <Proper k1="0.0" k2="0.12552" k3="1.807488" k4="1.389088" periodicity1="6" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="3.141592653589793" phase4="0.0" type1="CTL2" type2="CTL2" type3="CL" type4="OSL" />
    <Proper k1="0.0" k2="0.12552" k3="1.807488" k4="1.389088" periodicity1="6" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="3.141592653589793" phase4="0.0" type1="CTL3" type2="CTL2" type3="CL" type4="OSL" />
    <Proper k1="0.0" k2="1.3263280000000002" k3="2.3304880000000003" k4="3.1505520000000002" periodicity1="5" periodicity2="3" periodicity3="2" periodicity4="1" phase1="3.141592653589793" phase2="3.141592653589793" phase3="0.0" phase4="0.0" type1="CTL3" type2="CTL2" type3="CTL2" type4="CL" />
    <Proper k1="0.0" k2="1.3263280000000002" k3="2.3304880000000003" k4="3.1505520000000002" periodicity1="5" periodicity2="3" periodicity3="2" periodicity4="1" phase1="3.141592653589793" phase2="3.141592653589793" phase3="0.0" phase4="0.0" type1="CTL2" type2="CTL2" type3="CTL2" type4="CL" />
    <Proper k1="-1.794936" k2="2.568976" k3="-0.48116000000000003" k4="2.9413519999999997" periodicity1="4" periodicity2="3" periodicity3="2" periodicity4="1" phase1="1.0471975511965976" phase2="0.0" phase3="1.0471975511965976" phase4="3.141592653589793" type1="OSL" type2="CTL2" type3="CTL1" type4="OSL" />
    <Proper k1="0.0" k2="2.539688" k3="1.0627360000000001" k4="8.434944" periodicity1="4" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="1.0471975511965976" phase4="3.141592653589793" type1="OSLP" type2="CTL2" type3="CTL1" type4="OSL" />
    <Proper k1="0.0" k2="2.539688" k3="1.0627360000000001" k4="8.434944" periodicity1="4" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="1.0471975511965976" phase4="3.141592653589793" type1="OSLP" type2="CTL2" type3="CTL2" type4="OSL" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="CTL3" type2="CTL1" type3="CTL2" type4="OSL" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="CTL2" type2="CTL1" type3="CTL2" type4="OSL" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="CTL3" type2="CTL2" type3="CTL2" type4="OSL" />
    <Proper k1="0.0" periodicity1="3" phase1="0.0" type1="CTL2" type2="CTL2" type3="CTL2" type4="OSL" />
    <Proper k1="0.0" k2="0.6276" k3="6.079352" k4="3.502008" periodicity1="4" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="3.141592653589793" phase4="3.141592653589793" type1="CL" type2="OSL" type3="CTL1" type4="CTL2" />
    <Proper k1="0.0" k2="0.6276" k3="6.079352" k4="3.502008" periodicity1="4" periodicity2="3" periodicity3="2" periodicity4="1" phase1="0.0" phase2="3.141592653589793" phase3="3.141592653589793" phase4="3.141592653589793" type1="CL" type2="OSL" type3="CTL1" type4="CTL3" />
    <Proper k1="1.1171280000000001" k2="0.7238319999999999" k3="3.267704" periodicity1="3" periodicity2="2" periodicity3="1" phase1="3.141592653589793" phase2="0.0" phase3="3.141592653589793" type1="CL" type2="OSL" type3="CTL2" type4="CTL1" />
    <Proper k1="1.0878400000000001" periodicity1="3" phase1="0.0" type1="" type2="CTL2" type3="NTL" type4="" />
    <Proper k1="0.9623200000000001" periodicity1="3" phase1="0.0" type1="" type2="CTL5" type3="NTL" type4="" />
    <Proper k1="13.8072" k2="-1.6736000000000002" periodicity1="1" periodicity2="3" phase1="3.141592653589793" phase2="3.141592653589793" type1="NTL" type2="CTL2" type3="CTL2" type4="OSLP" />
    <Proper k1="0.8368000000000001" periodicity1="3" phase1="0.0" type1="" type2="CTL1" type3="CTL1" type4="" />
    <Proper k1="0.8368000000000001" periodicity1="3" phase1="0.0" type1="" type2="CTL1" type3="CTL2" type4="" />
    <Proper k1="0.8368000000000001" periodicity1="3" phase1="0.0" type1="" type2="CTL1" type3="CTL3" type4="" />
    <Proper k1="0.79496" periodicity1="3" phase1="0.0" type1="" type2="CTL2" type3="CTL2" type4="" />
    <Proper k1="0.66944" periodicity1="3" phase1="0.0" type1="" type2="CTL2" type3="CTL3" type4="" />
    <Proper k1="0.63806" periodicity1="3" phase1="0.0" type1="" type2="CTL3" type3="CTL3" type4="" />
    <Proper k1="0.25104" k2="0.14644000000000001" periodicity1="2" periodicity2="5" phase1="0.0" phase2="0.0" type1="CTL3" type2="CTL2" type3="CTL2" type4="CTL3" />
    <Proper k1="0.6778080000000001" k2="0.19664800000000002" k3="0.43932" k4="0.740568" periodicity1="2" periodicity2="3" periodicity3="4" periodicity4="5" phase1="0.0" phase2="3.141592653589793" phase3="0.0" phase4="0.0" type1="CTL2" type2="CTL2" type3="CTL2" type4="CTL3" />
    <Proper k1="0.42258400000000007" k2="0.594128" k3="0.309616" k4="0.40584800000000004" periodicity1="2" periodicity2="3" periodicity3="4" periodicity4="5" phase1="0.0" phase2="3.141592653589793" phase3="0.0" phase4="0.0" type1="CTL2" type2="CTL2" type3="CTL2" type4="CTL2" />
    <Proper k1="5.0208" k2="0.41840000000000005" k3="0.41840000000000005" periodicity1="1" periodicity2="2" periodicity3="3" phase1="3.141592653589793" phase2="3.141592653589793" phase3="3.141592653589793" type1="OSL" type2="PL" type3="OSL" type4="CTL2" />
    <Proper k1="0.0" periodicity1="1" phase1="0.0" type1="CTL1" type2="CTL1" type3="CTL2" type4="OSLP" />
  </PeriodicTorsionForce>
  <CustomTorsionForce energy="k*(theta-theta0)^2">
    <PerTorsionParameter name="k" />
    <PerTorsionParameter name="theta0" />
    <Improper k="401.664" theta0="0.0" type1="CL" type2="OSL" type3="CTL2" type4="OBL" />
  </CustomTorsionForce>
  <NonbondedForce coulomb14scale="1.0" lj14scale="1.0" useDispersionCorrection="False">
    <UseAttributeFromResidue name="charge" />
    <Atom epsilon="0.0" sigma="1.0" type="HL" />
    <Atom epsilon="0.0" sigma="1.0" type="HAL1" />
    <Atom epsilon="0.0" sigma="1.0" type="HAL2" />
    <Atom epsilon="0.0" sigma="1.0" type="HAL3" />
    <Atom epsilon="0.0" sigma="1.0" type="CL" />
    <Atom epsilon="0.0" sigma="1.0" type="CTL1" />
    <Atom epsilon="0.0" sigma="1.0" type="CTL2" />
    <Atom epsilon="0.0" sigma="1.0" type="CTL3" />
    <Atom epsilon="0.0" sigma="1.0" type="CTL5" />
    <Atom epsilon="0.0" sigma="1.0" type="NTL" />
    <Atom epsilon="0.0" sigma="1.0" type="OBL" />
    <Atom epsilon="0.0" sigma="1.0" type="OSL" />
    <Atom epsilon="0.0" sigma="1.0" type="O2L" />
    <Atom epsilon="0.0" sigma="1.0" type="OSLP" />
    <Atom epsilon="0.0" sigma="1.0" type="PL" />
    <Atom epsilon="0.0" sigma="1.0" type="HT" />
    <Atom epsilon="0.0" sigma="1.0" type="OT" />
  </NonbondedForce>
  <LennardJonesForce lj14scale="1.0" useDispersionCorrection="False">
    <Atom epsilon="0.192464" sigma="0.1247258205396475" type="HL" />
    <Atom epsilon="0.092048" sigma="0.2351972615890496" type="HAL1" />
    <Atom epsilon="0.117152" sigma="0.23876085646161097" type="HAL2" />
    <Atom epsilon="0.100416" sigma="0.23876085646161097" type="HAL3" />
    <Atom epsilon="0.29288000000000003" sigma="0.35635948725613575" type="CL" />
    <Atom epsilon="0.08368" epsilon14="0.04184" sigma="0.4053589167538544" sigma14="0.3385415128933289" type="CTL1" />
    <Atom epsilon="0.234304" epsilon14="0.04184" sigma="0.35814128469241635" sigma14="0.3385415128933289" type="CTL2" />
    <Atom epsilon="0.32635200000000003" epsilon14="0.04184" sigma="0.3634866770012585" sigma14="0.3385415128933289" type="CTL3" />
    <Atom epsilon="0.33472" epsilon14="0.04184" sigma="0.3670502718738198" sigma14="0.3385415128933289" type="CTL5" />
    <Atom epsilon="0.8368000000000001" sigma="0.3296325257119256" type="NTL" />
    <Atom epsilon="0.50208" epsilon14="0.50208" sigma="0.30290556416771536" sigma14="0.249451641079295" type="OBL" />
    <Atom epsilon="0.41840000000000005" sigma="0.29399657698631193" type="OSL" />
    <Atom epsilon="0.50208" sigma="0.30290556416771536" type="O2L" />
    <Atom epsilon="0.41840000000000005" sigma="0.29399657698631193" type="OSLP" />
    <Atom epsilon="2.44764" sigma="0.38308644880034587" type="PL" />
    <Atom epsilon="0.192464" sigma="0.04000135244450124" type="HT" />
    <Atom epsilon="0.6363864000000001" sigma="0.3150574226831496" type="OT" />
  </LennardJonesForce>
</ForceField>
