<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by the hil project for its tests and its emulated drive (hil drive-emu, its esi option):
     two standard CiA 402 servo drives laid out as vendors' ESI files lay theirs out (ETG.2000). -->
<EtherCATInfo Version="1.6">
  <Vendor>
    <Id>#x00000F1E</Id>
    <Name>hil</Name>
  </Vendor>
  <Descriptions>
    <Groups>
      <Group>
        <Type>ServoDrives</Type>
        <Name>Servo drives</Name>
      </Group>
    </Groups>
    <Devices>
    <Device Physics="YY">
      <!-- Fixed PDOs only (0x1701-0x1703 and 0x1B01-0x1B02, exclusive), no SDO information, distributed clocks the only mode: as many servo drives on the market are described -->
      <Type ProductCode="#x00000403" RevisionNo="#x00010000">hil-servo</Type>
      <Name LcId="1033">hil servo (fixed PDOs)</Name>
      <GroupType>ServoDrives</GroupType>
      <Profile>
        <ChannelInfo>
          <ProfileNo>402</ProfileNo>
        </ChannelInfo>
        <Dictionary>
          <DataTypes>
            <DataType><Name>USINT</Name><BitSize>8</BitSize></DataType>
            <DataType><Name>SINT</Name><BitSize>8</BitSize></DataType>
            <DataType><Name>UINT</Name><BitSize>16</BitSize></DataType>
            <DataType><Name>INT</Name><BitSize>16</BitSize></DataType>
            <DataType><Name>UDINT</Name><BitSize>32</BitSize></DataType>
            <DataType><Name>DINT</Name><BitSize>32</BitSize></DataType>
            <DataType><Name>STRING(22)</Name><BitSize>176</BitSize></DataType>
            <DataType>
              <Name>DT1018</Name>
              <BitSize>144</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>Vendor ID</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>Product code</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>Revision</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>Serial number</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1C12</Name>
              <BitSize>48</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>32</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1C32</Name>
              <BitSize>64</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>Synchronization type</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>Cycle time</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>32</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1701</Name>
              <BitSize>144</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1702</Name>
              <BitSize>144</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1703</Name>
              <BitSize>112</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1B01</Name>
              <BitSize>208</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>5</SubIdx>
                <Name>SubIndex 005</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>144</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>6</SubIdx>
                <Name>SubIndex 006</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>176</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1B02</Name>
              <BitSize>176</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>5</SubIdx>
                <Name>SubIndex 005</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>144</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
          </DataTypes>
          <Objects>
            <Object>
              <Index>#x1000</Index>
              <Name>Device type</Name>
              <Type>UDINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00020192</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1001</Index>
              <Name>Error register</Name>
              <Type>USINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x00</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1008</Index>
              <Name>Device name</Name>
              <Type>STRING(22)</Type>
              <BitSize>176</BitSize>
              <Info><DefaultString>hil servo (fixed PDOs)</DefaultString></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1018</Index>
              <Name>Identity</Name>
              <Type>DT1018</Type>
              <BitSize>144</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x04</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Vendor ID</Name>
                  <Info><DefaultValue>#x00000F1E</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Product code</Name>
                  <Info><DefaultValue>#x00000403</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Revision</Name>
                  <Info><DefaultValue>#x00010000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Serial number</Name>
                  <Info><DefaultValue>#x00000001</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1701</Index>
              <Name>CSP outputs</Name>
              <Type>DT1701</Type>
              <BitSize>144</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x04</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x60400010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x607A0020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x60B10020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x60B20010</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1702</Index>
              <Name>CST outputs</Name>
              <Type>DT1702</Type>
              <BitSize>144</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x04</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x60400010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x60710010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x60600008</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x00000008</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1703</Index>
              <Name>CSV outputs</Name>
              <Type>DT1703</Type>
              <BitSize>112</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x03</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x60400010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x60FF0020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x60B20010</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1B01</Index>
              <Name>Position inputs</Name>
              <Type>DT1B01</Type>
              <BitSize>208</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x06</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x603F0010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x60410010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x60640020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x60770010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 005</Name>
                  <Info><DefaultValue>#x60610008</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 006</Name>
                  <Info><DefaultValue>#x00000008</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1B02</Index>
              <Name>Position and velocity inputs</Name>
              <Type>DT1B02</Type>
              <BitSize>176</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x05</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x603F0010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x60410010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x60640020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x606C0020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 005</Name>
                  <Info><DefaultValue>#x60770010</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C12</Index>
              <Name>RxPDO assign</Name>
              <Type>DT1C12</Type>
              <BitSize>48</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x01</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x1701</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x0000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C13</Index>
              <Name>TxPDO assign</Name>
              <Type>DT1C12</Type>
              <BitSize>48</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x01</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x1B01</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x0000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C32</Index>
              <Name>SM output parameter</Name>
              <Type>DT1C32</Type>
              <BitSize>64</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x02</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Synchronization type</Name>
                  <Info><DefaultValue>#x0002</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Cycle time</Name>
                  <Info><DefaultValue>#x000F4240</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x603F</Index>
              <Name>Error code</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6040</Index>
              <Name>Controlword</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6041</Index>
              <Name>Statusword</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6060</Index>
              <Name>Modes of operation</Name>
              <Type>SINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x08</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6061</Index>
              <Name>Modes of operation display</Name>
              <Type>SINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x00</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6064</Index>
              <Name>Position actual value</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x606C</Index>
              <Name>Velocity actual value</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6071</Index>
              <Name>Target torque</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6077</Index>
              <Name>Torque actual value</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x607A</Index>
              <Name>Target position</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60B1</Index>
              <Name>Velocity offset</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60B2</Index>
              <Name>Torque offset</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60FF</Index>
              <Name>Target velocity</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6502</Index>
              <Name>Supported drive modes</Name>
              <Type>UDINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000380</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
          </Objects>
        </Dictionary>
      </Profile>
      <Fmmu>Outputs</Fmmu>
      <Fmmu>Inputs</Fmmu>
      <Sm DefaultSize="128" StartAddress="#x1000" ControlByte="#x26" Enable="1">MBoxOut</Sm>
      <Sm DefaultSize="128" StartAddress="#x1080" ControlByte="#x22" Enable="1">MBoxIn</Sm>
      <Sm StartAddress="#x1100" ControlByte="#x64" Enable="1">Outputs</Sm>
      <Sm StartAddress="#x1400" ControlByte="#x20" Enable="1">Inputs</Sm>
        <RxPdo Fixed="1" Sm="2">
          <Index>#x1701</Index>
          <Name>CSP outputs</Name>
          <Exclude>#x1702</Exclude>
          <Exclude>#x1703</Exclude>
          <Entry>
            <Index>#x6040</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x607A</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x60B1</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x60B2</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
        </RxPdo>
        <RxPdo Fixed="1">
          <Index>#x1702</Index>
          <Name>CST outputs</Name>
          <Exclude>#x1701</Exclude>
          <Exclude>#x1703</Exclude>
          <Entry>
            <Index>#x6040</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6071</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6060</Index>
            <SubIndex>0</SubIndex>
            <BitLen>8</BitLen>
          </Entry>
          <Entry>
            <Index>#x0</Index>
            <BitLen>8</BitLen>
          </Entry>
        </RxPdo>
        <RxPdo Fixed="1">
          <Index>#x1703</Index>
          <Name>CSV outputs</Name>
          <Exclude>#x1701</Exclude>
          <Exclude>#x1702</Exclude>
          <Entry>
            <Index>#x6040</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x60FF</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x60B2</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
        </RxPdo>
        <TxPdo Fixed="1" Sm="3">
          <Index>#x1B01</Index>
          <Name>Position inputs</Name>
          <Exclude>#x1B02</Exclude>
          <Entry>
            <Index>#x603F</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6041</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6064</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x6077</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6061</Index>
            <SubIndex>0</SubIndex>
            <BitLen>8</BitLen>
          </Entry>
          <Entry>
            <Index>#x0</Index>
            <BitLen>8</BitLen>
          </Entry>
        </TxPdo>
        <TxPdo Fixed="1">
          <Index>#x1B02</Index>
          <Name>Position and velocity inputs</Name>
          <Exclude>#x1B01</Exclude>
          <Entry>
            <Index>#x603F</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6041</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6064</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x606C</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
          <Entry>
            <Index>#x6077</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
        </TxPdo>
      <Mailbox DataLinkLayer="1">
        <CoE SdoInfo="0" PdoAssign="1" PdoConfig="0" CompleteAccess="0">
          <InitCmd>
            <Transition>PS</Transition>
            <Index>#x6060</Index>
            <SubIndex>0</SubIndex>
            <Data>08</Data>
            <Comment>Modes of operation</Comment>
          </InitCmd>
        </CoE>
      </Mailbox>
      <Dc>
          <OpMode>
            <Name>DC</Name>
            <Desc>DC-Synchron</Desc>
            <AssignActivate>#x300</AssignActivate>
            <CycleTimeSync0 Factor="1">0</CycleTimeSync0>
            <ShiftTimeSync0>0</ShiftTimeSync0>
          </OpMode>
      </Dc>
    </Device>
    <Device Physics="YY">
      <!-- Configurable PDOs 0x1600 and 0x1A00 (eight entries each), SM-synchronous or on distributed clocks -->
      <Type ProductCode="#x00000404" RevisionNo="#x00010000">hil-servo</Type>
      <Name LcId="1033">hil servo (configurable PDOs)</Name>
      <GroupType>ServoDrives</GroupType>
      <Profile>
        <ChannelInfo>
          <ProfileNo>402</ProfileNo>
        </ChannelInfo>
        <Dictionary>
          <DataTypes>
            <DataType><Name>USINT</Name><BitSize>8</BitSize></DataType>
            <DataType><Name>SINT</Name><BitSize>8</BitSize></DataType>
            <DataType><Name>UINT</Name><BitSize>16</BitSize></DataType>
            <DataType><Name>INT</Name><BitSize>16</BitSize></DataType>
            <DataType><Name>UDINT</Name><BitSize>32</BitSize></DataType>
            <DataType><Name>DINT</Name><BitSize>32</BitSize></DataType>
            <DataType><Name>STRING(29)</Name><BitSize>232</BitSize></DataType>
            <DataType>
              <Name>DT1018</Name>
              <BitSize>144</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>Vendor ID</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>Product code</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>Revision</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>Serial number</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1C12</Name>
              <BitSize>48</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>32</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1C32</Name>
              <BitSize>64</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>ro</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>Synchronization type</Name>
                <Type>UINT</Type>
                <BitSize>16</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>Cycle time</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>32</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1600</Name>
              <BitSize>272</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>5</SubIdx>
                <Name>SubIndex 005</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>144</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>6</SubIdx>
                <Name>SubIndex 006</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>176</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>7</SubIdx>
                <Name>SubIndex 007</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>208</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>8</SubIdx>
                <Name>SubIndex 008</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>240</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
            <DataType>
              <Name>DT1A00</Name>
              <BitSize>272</BitSize>
              <SubItem>
                <SubIdx>0</SubIdx>
                <Name>SubIndex 000</Name>
                <Type>USINT</Type>
                <BitSize>8</BitSize>
                <BitOffs>0</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>1</SubIdx>
                <Name>SubIndex 001</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>16</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>2</SubIdx>
                <Name>SubIndex 002</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>48</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>3</SubIdx>
                <Name>SubIndex 003</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>80</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>4</SubIdx>
                <Name>SubIndex 004</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>112</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>5</SubIdx>
                <Name>SubIndex 005</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>144</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>6</SubIdx>
                <Name>SubIndex 006</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>176</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>7</SubIdx>
                <Name>SubIndex 007</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>208</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
              <SubItem>
                <SubIdx>8</SubIdx>
                <Name>SubIndex 008</Name>
                <Type>UDINT</Type>
                <BitSize>32</BitSize>
                <BitOffs>240</BitOffs>
                <Flags><Access>rw</Access></Flags>
              </SubItem>
            </DataType>
          </DataTypes>
          <Objects>
            <Object>
              <Index>#x1000</Index>
              <Name>Device type</Name>
              <Type>UDINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00020192</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1001</Index>
              <Name>Error register</Name>
              <Type>USINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x00</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1008</Index>
              <Name>Device name</Name>
              <Type>STRING(29)</Type>
              <BitSize>232</BitSize>
              <Info><DefaultString>hil servo (configurable PDOs)</DefaultString></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1018</Index>
              <Name>Identity</Name>
              <Type>DT1018</Type>
              <BitSize>144</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x04</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Vendor ID</Name>
                  <Info><DefaultValue>#x00000F1E</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Product code</Name>
                  <Info><DefaultValue>#x00000404</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Revision</Name>
                  <Info><DefaultValue>#x00010000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Serial number</Name>
                  <Info><DefaultValue>#x00000001</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
            <Object>
              <Index>#x1600</Index>
              <Name>Outputs</Name>
              <Type>DT1600</Type>
              <BitSize>272</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x02</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x60400010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x607A0020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 005</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 006</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 007</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 008</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1A00</Index>
              <Name>Inputs</Name>
              <Type>DT1A00</Type>
              <BitSize>272</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x02</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x60410010</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x60640020</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 003</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 004</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 005</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 006</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 007</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 008</Name>
                  <Info><DefaultValue>#x00000000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C12</Index>
              <Name>RxPDO assign</Name>
              <Type>DT1C12</Type>
              <BitSize>48</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x01</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x1600</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x0000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C13</Index>
              <Name>TxPDO assign</Name>
              <Type>DT1C12</Type>
              <BitSize>48</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x01</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 001</Name>
                  <Info><DefaultValue>#x1A00</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>SubIndex 002</Name>
                  <Info><DefaultValue>#x0000</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access WriteRestrictions="PreOP">rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x1C32</Index>
              <Name>SM output parameter</Name>
              <Type>DT1C32</Type>
              <BitSize>64</BitSize>
              <Info>
                <SubItem>
                  <Name>SubIndex 000</Name>
                  <Info><DefaultValue>#x02</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Synchronization type</Name>
                  <Info><DefaultValue>#x0001</DefaultValue></Info>
                </SubItem>
                <SubItem>
                  <Name>Cycle time</Name>
                  <Info><DefaultValue>#x000F4240</DefaultValue></Info>
                </SubItem>
              </Info>
              <Flags><Access>rw</Access></Flags>
            </Object>
            <Object>
              <Index>#x603F</Index>
              <Name>Error code</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6040</Index>
              <Name>Controlword</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6041</Index>
              <Name>Statusword</Name>
              <Type>UINT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6060</Index>
              <Name>Modes of operation</Name>
              <Type>SINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x08</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6061</Index>
              <Name>Modes of operation display</Name>
              <Type>SINT</Type>
              <BitSize>8</BitSize>
              <Info><DefaultValue>#x00</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6064</Index>
              <Name>Position actual value</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x606C</Index>
              <Name>Velocity actual value</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6071</Index>
              <Name>Target torque</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6077</Index>
              <Name>Torque actual value</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x607A</Index>
              <Name>Target position</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60B1</Index>
              <Name>Velocity offset</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60B2</Index>
              <Name>Torque offset</Name>
              <Type>INT</Type>
              <BitSize>16</BitSize>
              <Info><DefaultValue>#x0000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x60FF</Index>
              <Name>Target velocity</Name>
              <Type>DINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000000</DefaultValue></Info>
              <Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags>
            </Object>
            <Object>
              <Index>#x6502</Index>
              <Name>Supported drive modes</Name>
              <Type>UDINT</Type>
              <BitSize>32</BitSize>
              <Info><DefaultValue>#x00000380</DefaultValue></Info>
              <Flags><Access>ro</Access></Flags>
            </Object>
          </Objects>
        </Dictionary>
      </Profile>
      <Fmmu>Outputs</Fmmu>
      <Fmmu>Inputs</Fmmu>
      <Sm DefaultSize="128" StartAddress="#x1000" ControlByte="#x26" Enable="1">MBoxOut</Sm>
      <Sm DefaultSize="128" StartAddress="#x1080" ControlByte="#x22" Enable="1">MBoxIn</Sm>
      <Sm StartAddress="#x1100" ControlByte="#x64" Enable="1">Outputs</Sm>
      <Sm StartAddress="#x1400" ControlByte="#x20" Enable="1">Inputs</Sm>
        <RxPdo Fixed="0" Sm="2">
          <Index>#x1600</Index>
          <Name>Outputs</Name>
          <Entry>
            <Index>#x6040</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x607A</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
        </RxPdo>
        <TxPdo Fixed="0" Sm="3">
          <Index>#x1A00</Index>
          <Name>Inputs</Name>
          <Entry>
            <Index>#x6041</Index>
            <SubIndex>0</SubIndex>
            <BitLen>16</BitLen>
          </Entry>
          <Entry>
            <Index>#x6064</Index>
            <SubIndex>0</SubIndex>
            <BitLen>32</BitLen>
          </Entry>
        </TxPdo>
      <Mailbox DataLinkLayer="1">
        <CoE SdoInfo="0" PdoAssign="1" PdoConfig="1" CompleteAccess="0">
          <InitCmd>
            <Transition>PS</Transition>
            <Index>#x6060</Index>
            <SubIndex>0</SubIndex>
            <Data>08</Data>
            <Comment>Modes of operation</Comment>
          </InitCmd>
        </CoE>
      </Mailbox>
      <Dc>
          <OpMode>
            <Name>SM</Name>
            <Desc>SM-Synchron</Desc>
            <AssignActivate>#x0</AssignActivate>
            <CycleTimeSync0 Factor="1">0</CycleTimeSync0>
            <ShiftTimeSync0>0</ShiftTimeSync0>
          </OpMode>
          <OpMode>
            <Name>DC</Name>
            <Desc>DC-Synchron</Desc>
            <AssignActivate>#x300</AssignActivate>
            <CycleTimeSync0 Factor="1">0</CycleTimeSync0>
            <ShiftTimeSync0>0</ShiftTimeSync0>
          </OpMode>
      </Dc>
    </Device>
    </Devices>
  </Descriptions>
</EtherCATInfo>
