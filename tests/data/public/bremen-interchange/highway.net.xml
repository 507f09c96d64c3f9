<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2023-07-26 13:19:34 by Eclipse SUMO netedit Version v1_14_1+8770-d8469bdc8ac
<configuration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/neteditConfiguration.xsd">

    <input>
        <sumo-net-file value="D:\Repos\sumo\tools\game\highway\highway.net.xml"/>
    </input>

    <output>
        <output-file value="D:\Repos\sumo\tools\game\highway\highway.net.xml"/>
    </output>

    <processing>
        <geometry.min-radius.fix.railways value="false"/>
        <geometry.max-grade.fix value="false"/>
        <offset.disable-normalization value="true"/>
        <lefthand value="0"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
        <junctions.corner-detail value="0"/>
        <junctions.limit-turn-speed value="-1.00"/>
        <rectangular-lane-cut value="0"/>
    </junctions>

    <pedestrian>
        <walkingareas value="0"/>
    </pedestrian>

</configuration>
-->

<net version="1.16" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="-498221.06,-5876450.52" convBoundary="272.55,0.00,2986.43,1606.94" origBoundary="8.973461,53.037575,9.019344,53.059235" projParameter="+proj=utm +zone=32 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"/>

    <edge id=":1285390101_0" function="internal">
        <lane id=":1285390101_0_0" index="0" speed="33.33" length="8.97" shape="602.24,506.30 604.55,504.97 606.17,504.10 607.66,503.06 609.56,501.23"/>
    </edge>
    <edge id=":1285390101_1" function="internal">
        <lane id=":1285390101_1_0" index="0" speed="27.77" length="9.33" shape="604.51,509.06 606.55,507.22 608.19,506.23 609.84,505.25 611.89,503.42"/>
    </edge>
    <edge id=":1658939360_0" function="internal">
        <lane id=":1658939360_0_0" index="0" speed="44.44" length="4.81" shape="2125.95,1330.44 2123.68,1334.67"/>
        <lane id=":1658939360_0_1" index="1" speed="44.44" length="4.81" shape="2124.26,1333.16 2122.08,1337.44"/>
        <lane id=":1658939360_0_2" index="2" speed="44.44" length="4.81" shape="2122.57,1335.87 2120.48,1340.21"/>
    </edge>
    <edge id=":1658939377_0" function="internal">
        <lane id=":1658939377_0_0" index="0" speed="44.44" length="0.33" shape="2134.43,1340.89 2134.63,1341.00"/>
        <lane id=":1658939377_0_1" index="1" speed="44.44" length="0.33" shape="2132.83,1343.66 2133.11,1343.82"/>
        <lane id=":1658939377_0_2" index="2" speed="44.44" length="0.33" shape="2131.23,1346.43 2131.60,1346.64"/>
    </edge>
    <edge id=":1658965289_0" function="internal">
        <lane id=":1658965289_0_0" index="0" speed="33.33" length="6.74" shape="771.15,395.15 769.53,396.29 768.22,396.78 766.93,397.31 765.39,398.52"/>
    </edge>
    <edge id=":1658965289_1" function="internal">
        <lane id=":1658965289_1_0" index="0" speed="33.33" length="7.53" shape="769.44,392.30 767.70,393.65 766.26,394.27 764.84,394.90 763.11,396.27"/>
    </edge>
    <edge id=":1658965296_0" function="internal">
        <lane id=":1658965296_0_0" index="0" speed="33.33" length="0.27" shape="719.00,428.43 718.84,428.59"/>
        <lane id=":1658965296_0_1" index="1" speed="33.33" length="0.27" shape="716.71,426.19 716.50,426.41"/>
    </edge>
    <edge id=":1658965297_0" function="internal">
        <lane id=":1658965297_0_0" index="0" speed="33.33" length="0.30" shape="729.13,435.12 728.93,435.32"/>
        <lane id=":1658965297_0_1" index="1" speed="33.33" length="0.30" shape="726.86,432.87 726.64,433.09"/>
    </edge>
    <edge id=":1658965305_0" function="internal">
        <lane id=":1658965305_0_0" index="0" speed="33.33" length="14.32" shape="778.64,476.39 782.66,478.39 785.96,479.26 788.97,479.83 792.13,480.94"/>
    </edge>
    <edge id=":1658965305_1" function="internal">
        <lane id=":1658965305_1_0" index="0" speed="26.38" length="15.27" shape="776.94,479.10 781.29,481.23 784.90,482.19 788.11,482.88 791.23,484.22"/>
    </edge>
    <edge id=":1658965310_0" function="internal">
        <lane id=":1658965310_0_0" index="0" speed="33.33" length="8.21" shape="656.89,511.56 655.09,513.16 653.61,513.97 652.11,514.77 650.28,516.35"/>
    </edge>
    <edge id=":1658965317_0" function="internal">
        <lane id=":1658965317_0_0" index="0" speed="19.44" length="5.64" shape="1089.72,673.98 1090.94,675.13 1091.77,675.92 1092.67,676.63 1094.07,677.55"/>
    </edge>
    <edge id=":1658965317_1" function="internal">
        <lane id=":1658965317_1_0" index="0" speed="19.44" length="5.97" shape="1087.61,676.69 1092.39,680.27"/>
    </edge>
    <edge id=":1659040788_0" function="internal">
        <lane id=":1659040788_0_0" index="0" speed="33.33" length="6.57" shape="716.54,389.13 717.77,387.67 718.39,386.49 718.78,385.18 719.34,383.30"/>
    </edge>
    <edge id=":1659040788_1" function="internal">
        <lane id=":1659040788_1_0" index="0" speed="33.33" length="7.17" shape="718.85,391.35 720.12,389.67 720.70,388.31 721.28,386.94 722.57,385.28"/>
    </edge>
    <edge id=":1659040809_0" function="internal">
        <lane id=":1659040809_0_0" index="0" speed="33.33" length="0.30" shape="694.46,412.16 694.67,411.94"/>
        <lane id=":1659040809_0_1" index="1" speed="33.33" length="0.30" shape="696.77,414.38 696.98,414.16"/>
    </edge>
    <edge id=":1659040831_0" function="internal">
        <lane id=":1659040831_0_0" index="0" speed="33.33" length="0.30" shape="704.98,419.10 705.19,418.89"/>
        <lane id=":1659040831_0_1" index="1" speed="33.33" length="0.30" shape="707.27,421.33 707.48,421.12"/>
    </edge>
    <edge id=":1659040835_0" function="internal">
        <lane id=":1659040835_0_0" index="0" speed="33.33" length="6.80" shape="669.04,404.02 670.53,405.35 671.29,406.54 672.07,407.72 673.58,409.01"/>
    </edge>
    <edge id=":1659040835_1" function="internal">
        <lane id=":1659040835_1_0" index="0" speed="33.33" length="7.46" shape="666.66,406.38 668.34,407.78 669.24,409.03 670.15,410.29 671.83,411.69"/>
    </edge>
    <edge id=":2001841184_0" function="internal">
        <lane id=":2001841184_0_0" index="0" speed="44.44" length="0.27" shape="1000.20,627.34 1000.36,627.45"/>
        <lane id=":2001841184_0_1" index="1" speed="44.44" length="0.27" shape="998.39,629.98 998.62,630.13"/>
        <lane id=":2001841184_0_2" index="2" speed="44.44" length="0.27" shape="996.58,632.62 996.87,632.81"/>
    </edge>
    <edge id=":2024041878_0" function="internal">
        <lane id=":2024041878_0_0" index="0" speed="44.44" length="8.00" shape="1416.80,888.63 1423.58,892.81"/>
        <lane id=":2024041878_0_1" index="1" speed="44.44" length="8.00" shape="1415.11,891.35 1421.92,895.55"/>
        <lane id=":2024041878_0_2" index="2" speed="44.44" length="8.00" shape="1413.41,894.06 1420.25,898.28"/>
    </edge>
    <edge id=":2112411742_0" function="internal">
        <lane id=":2112411742_0_0" index="0" speed="33.33" length="0.30" shape="651.85,456.54 652.06,456.32"/>
        <lane id=":2112411742_0_1" index="1" speed="33.33" length="0.30" shape="654.17,458.75 654.37,458.54"/>
    </edge>
    <edge id=":2112411743_0" function="internal">
        <lane id=":2112411743_0_0" index="0" speed="33.33" length="0.23" shape="687.47,477.84 687.35,477.97"/>
        <lane id=":2112411743_0_1" index="1" speed="33.33" length="0.23" shape="685.18,475.61 684.98,475.82"/>
    </edge>
    <edge id=":2113031281_0" function="internal">
        <lane id=":2113031281_0_0" index="0" speed="33.33" length="0.30" shape="630.20,479.27 630.41,479.05"/>
        <lane id=":2113031281_0_1" index="1" speed="33.33" length="0.30" shape="632.53,481.46 632.73,481.26"/>
    </edge>
    <edge id=":21721178_0" function="internal">
        <lane id=":21721178_0_0" index="0" speed="33.33" length="0.29" shape="676.90,472.11 676.71,472.30"/>
        <lane id=":21721178_0_1" index="1" speed="33.33" length="0.29" shape="674.60,469.88 674.39,470.11"/>
    </edge>
    <edge id=":30397945_0" function="internal">
        <lane id=":30397945_0_0" index="0" speed="33.33" length="0.30" shape="663.45,462.94 663.65,462.74"/>
        <lane id=":30397945_0_1" index="1" speed="33.33" length="0.30" shape="665.76,465.15 665.98,464.93"/>
    </edge>
    <edge id=":J1_0" function="internal">
        <lane id=":J1_0_0" index="0" speed="38.88" length="3.92" shape="1235.40,770.90 1236.24,771.67 1236.63,772.40 1237.02,773.13 1237.87,773.88"/>
    </edge>
    <edge id=":J1_1" function="internal">
        <lane id=":J1_1_0" index="0" speed="44.44" length="4.48" shape="1232.55,774.07 1236.18,776.59"/>
        <lane id=":J1_1_1" index="1" speed="44.44" length="4.48" shape="1230.81,776.75 1234.49,779.31"/>
        <lane id=":J1_1_2" index="2" speed="44.44" length="4.48" shape="1229.07,779.44 1232.80,782.03"/>
    </edge>
    <edge id=":J2_0" function="internal">
        <lane id=":J2_0_0" index="0" speed="26.38" length="0.30" shape="1190.87,737.81 1191.11,737.97"/>
        <lane id=":J2_0_1" index="1" speed="26.38" length="0.30" shape="1189.10,740.47 1189.35,740.64"/>
    </edge>
    <edge id=":J3_0" function="internal">
        <lane id=":J3_0_0" index="0" speed="33.33" length="8.40" shape="1201.27,744.64 1203.06,746.41 1203.74,748.18 1204.42,749.94 1206.20,751.71"/>
        <lane id=":J3_0_1" index="1" speed="33.33" length="8.40" shape="1199.52,747.32 1206.20,751.71"/>
    </edge>

    <edge id="145354574" from="1658965281" to="2001841184" priority="13" type="highway.motorway" shape="535.71,337.09 599.05,377.18 750.89,473.31 876.19,552.22 995.84,634.05">
        <lane id="145354574_0" index="0" speed="44.44" length="547.68" shape="539.99,330.33 603.33,370.42 755.16,466.55 880.58,545.53 1000.20,627.34"/>
        <lane id="145354574_1" index="1" speed="44.44" length="547.68" shape="538.28,333.03 601.62,373.12 753.45,469.25 878.82,548.21 998.39,629.98"/>
        <lane id="145354574_2" index="2" speed="44.44" length="547.68" shape="536.57,335.74 599.91,375.83 751.74,471.96 877.07,550.88 996.58,632.62"/>
    </edge>
    <edge id="145354802" from="1658965271" to="1658965289" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="145354802_0" index="0" speed="33.33" length="364.00" shape="1028.67,136.77 769.44,392.30"/>
    </edge>
    <edge id="145354804" from="1659040839" to="1285389396" priority="12" type="highway.motorway_link" spreadType="center" shape="599.99,412.07 550.12,381.92 272.55,199.05">
        <lane id="145354804_0" index="0" speed="33.33" length="379.18" shape="590.16,406.13 550.12,381.92 272.55,199.05"/>
    </edge>
    <edge id="153177809" from="1658939360" to="1658939377" priority="13" type="highway.motorway" spreadType="center">
        <lane id="153177809_0" index="0" speed="44.44" length="12.42" shape="2123.68,1334.67 2134.43,1340.89"/>
        <lane id="153177809_1" index="1" speed="44.44" length="12.42" shape="2122.08,1337.44 2132.83,1343.66"/>
        <lane id="153177809_2" index="2" speed="44.44" length="12.42" shape="2120.48,1340.21 2131.23,1346.43"/>
    </edge>
    <edge id="153177820" from="1658939377" to="2055321499" priority="13" type="highway.motorway" spreadType="center" shape="2132.97,1343.74 2209.03,1384.59 2271.89,1416.10 2339.86,1446.94 2408.36,1475.43 2481.49,1501.95 2542.83,1522.08 2604.11,1540.19 2650.55,1552.62 2675.69,1558.85 2756.06,1576.34 2845.85,1591.79 2933.16,1602.29 2966.77,1605.57 2986.43,1606.94">
        <lane id="153177820_0" index="0" speed="44.44" length="900.32" shape="2134.63,1341.00 2210.50,1381.75 2273.27,1413.21 2341.14,1444.00 2409.52,1472.45 2482.53,1498.92 2543.78,1519.02 2604.98,1537.11 2651.35,1549.52 2676.42,1555.73 2756.67,1573.20 2846.31,1588.62 2933.51,1599.11 2967.04,1602.38 2986.65,1603.75"/>
        <lane id="153177820_1" index="1" speed="44.44" length="900.32" shape="2133.11,1343.82 2209.03,1384.59 2271.89,1416.10 2339.86,1446.94 2408.36,1475.43 2481.49,1501.95 2542.83,1522.08 2604.11,1540.19 2650.55,1552.62 2675.69,1558.85 2756.06,1576.34 2845.85,1591.79 2933.16,1602.29 2966.77,1605.57 2986.43,1606.94"/>
        <lane id="153177820_2" index="2" speed="44.44" length="900.32" shape="2131.60,1346.64 2207.56,1387.43 2270.51,1418.99 2338.58,1449.88 2407.20,1478.41 2480.45,1504.98 2541.88,1525.14 2603.24,1543.27 2649.75,1555.72 2674.96,1561.97 2755.45,1579.48 2845.39,1594.96 2932.81,1605.47 2966.50,1608.76 2986.21,1610.13"/>
    </edge>
    <edge id="153180750" from="1658965247" to="1658965296" priority="13" type="highway.motorway" spreadType="center" shape="1142.81,12.65 1097.11,53.59 1013.34,133.82 863.17,279.10 717.76,427.40">
        <lane id="153180750_0" index="0" speed="33.33" length="593.85" shape="1143.88,13.84 1098.20,54.76 1014.45,134.97 864.30,280.24 719.00,428.43"/>
        <lane id="153180750_1" index="1" speed="33.33" length="593.85" shape="1141.74,11.46 1096.02,52.42 1012.23,132.67 862.04,277.96 716.71,426.19"/>
    </edge>
    <edge id="153180751" from="1658965271" to="1658965317" priority="12" type="highway.motorway_link" shape="1037.46,128.11 965.03,224.17 941.35,263.90 925.74,298.96 910.98,349.55 910.07,392.27 916.75,455.63 946.82,534.64 977.38,573.14 1016.15,608.50 1104.12,689.39">
        <lane id="153180751_0" index="0" speed="19.44" length="633.89" shape="1031.24,139.02 966.36,225.06 942.77,264.64 927.25,299.51 912.58,349.80 911.67,392.20 918.32,455.26 948.23,533.84 978.55,572.04 1017.23,607.32 1089.72,673.98"/>
    </edge>
    <edge id="153180753" from="1658965305" to="1658965317" priority="12" type="highway.motorway_link" shape="777.49,477.56 830.38,510.46 1104.12,689.39">
        <lane id="153180753_0" index="0" speed="19.44" length="353.40" shape="791.23,484.22 831.24,509.11 1087.61,676.69"/>
    </edge>
    <edge id="153180754" from="1658965297" to="2112411743" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="153180754_0" index="0" speed="33.33" length="59.39" shape="728.93,435.32 687.47,477.84"/>
        <lane id="153180754_1" index="1" speed="33.33" length="59.39" shape="726.64,433.09 685.18,475.61"/>
    </edge>
    <edge id="153180756" from="1659040835" to="1658965305" priority="12" type="highway.motorway_link" spreadType="center" shape="674.11,411.27 725.33,444.85 777.49,477.56">
        <lane id="153180756_0" index="0" speed="33.33" length="124.85" acceleration="1" shape="673.58,409.01 726.19,443.50 778.64,476.39"/>
        <lane id="153180756_1" index="1" speed="33.33" length="124.85" shape="671.83,411.69 724.47,446.20 776.94,479.10"/>
    </edge>
    <edge id="153180757" from="1658965305" to="1658965289" priority="12" type="highway.motorway_link" spreadType="center" shape="777.49,477.56 784.65,477.28 805.00,487.24 825.60,493.27 840.03,493.92 852.42,491.35 865.54,486.48 875.27,479.23 883.42,471.24 889.33,463.14 893.21,454.53 897.55,439.76 898.53,424.41 896.34,411.07 891.73,398.56 884.86,386.61 874.23,375.80 863.01,369.20 847.75,364.88 833.34,362.62 821.02,364.20 808.48,368.83 790.06,378.08 770.03,396.16 763.50,398.15">
        <lane id="153180757_0" index="0" speed="33.33" length="321.81" shape="792.13,480.94 805.00,487.24 825.60,493.27 840.03,493.92 852.42,491.35 865.54,486.48 875.27,479.23 883.42,471.24 889.33,463.14 893.21,454.53 897.55,439.76 898.53,424.41 896.34,411.07 891.73,398.56 884.86,386.61 874.23,375.80 863.01,369.20 847.75,364.88 833.34,362.62 821.02,364.20 808.48,368.83 790.06,378.08 771.15,395.15"/>
    </edge>
    <edge id="153189949" from="1659040831" to="1659040645" priority="13" type="highway.motorway" spreadType="center" shape="706.23,420.11 849.92,272.10 999.52,126.84 1133.59,0.00">
        <lane id="153189949_0" index="0" speed="33.33" length="599.22" shape="705.19,418.89 848.79,270.97 998.41,125.68 1132.49,-1.16"/>
        <lane id="153189949_1" index="1" speed="33.33" length="599.22" shape="707.48,421.12 851.05,273.23 1000.63,128.00 1134.69,1.16"/>
    </edge>
    <edge id="153189955" from="1659040788" to="1659040835" priority="12" type="highway.motorway_link" spreadType="center" shape="716.62,391.36 719.68,382.29 736.57,360.51 742.86,340.27 744.52,328.52 741.75,312.00 736.27,298.58 727.15,285.61 718.18,276.80 707.28,270.16 690.45,264.40 678.23,263.38 666.24,264.03 653.76,267.32 640.86,273.91 628.10,284.69 620.89,295.76 614.77,309.84 612.42,321.20 613.13,339.60 620.20,358.62 634.27,377.22 646.77,388.59 669.89,404.61 674.11,411.27">
        <lane id="153189955_0" index="0" speed="33.33" length="366.47" shape="719.34,383.30 719.68,382.29 736.57,360.51 742.86,340.27 744.52,328.52 741.75,312.00 736.27,298.58 727.15,285.61 718.18,276.80 707.28,270.16 690.45,264.40 678.23,263.38 666.24,264.03 653.76,267.32 640.86,273.91 628.10,284.69 620.89,295.76 614.77,309.84 612.42,321.20 613.13,339.60 620.20,358.62 634.27,377.22 646.77,388.59 669.04,404.02"/>
    </edge>
    <edge id="153189975" from="1659041103" to="1285390101" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="153189975_0" index="0" speed="22.22" length="368.83" shape="353.52,779.32 604.51,509.06"/>
    </edge>
    <edge id="153189984" from="1659040809" to="1659040788" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="153189984_0" index="0" speed="33.33" length="31.60" shape="694.67,411.94 716.54,389.13"/>
        <lane id="153189984_1" index="1" speed="33.33" length="31.60" shape="696.98,414.16 718.85,391.35"/>
    </edge>
    <edge id="153189987" from="1285390101" to="2113031281" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="153189987_0" index="0" speed="33.33" length="30.14" acceleration="1" shape="609.56,501.23 630.20,479.27"/>
        <lane id="153189987_1" index="1" speed="33.33" length="30.14" shape="611.89,503.42 632.53,481.46"/>
    </edge>
    <edge id="153190012" from="1659040839" to="1285390101" priority="12" type="highway.motorway_link" spreadType="center" shape="599.99,412.07 588.25,409.37 569.72,400.75 553.71,397.45 544.07,397.48 532.71,399.73 518.95,404.81 507.65,412.27 501.68,417.89 495.49,425.60 491.95,431.43 489.11,437.81 486.63,443.91 485.10,449.68 483.43,461.99 484.22,472.92 486.78,483.18 490.19,491.90 495.45,500.62 501.07,507.54 505.76,512.45 511.45,516.92 517.21,521.03 523.63,524.34 530.07,526.55 537.39,528.40 544.21,529.60 551.57,529.61 560.77,528.60 570.43,526.19 580.03,522.15 589.13,516.58 600.35,507.48 613.69,499.17">
        <lane id="153190012_0" index="0" speed="33.33" length="307.57" shape="588.80,409.50 588.25,409.37 569.72,400.75 553.71,397.45 544.07,397.48 532.71,399.73 518.95,404.81 507.65,412.27 501.68,417.89 495.49,425.60 491.95,431.43 489.11,437.81 486.63,443.91 485.10,449.68 483.43,461.99 484.22,472.92 486.78,483.18 490.19,491.90 495.45,500.62 501.07,507.54 505.76,512.45 511.45,516.92 517.21,521.03 523.63,524.34 530.07,526.55 537.39,528.40 544.21,529.60 551.57,529.61 560.77,528.60 570.43,526.19 580.03,522.15 589.13,516.58 600.35,507.48 602.24,506.30"/>
    </edge>
    <edge id="153190017" from="1659040662" to="1659040835" priority="12" type="highway.motorway_link" spreadType="center" shape="299.74,166.29 383.37,219.07 400.91,230.83 524.86,313.30 674.11,411.27">
        <lane id="153190017_0" index="0" speed="33.33" length="438.51" shape="299.74,166.29 383.37,219.07 400.91,230.83 524.86,313.30 666.66,406.38"/>
    </edge>
    <edge id="153190025" from="1659040788" to="1659040654" priority="12" type="highway.motorway_link" spreadType="center" shape="716.62,391.36 759.74,347.30 772.13,332.11 838.62,265.67 998.92,110.56">
        <lane id="153190025_0" index="0" speed="33.33" length="389.80" shape="722.57,385.28 759.74,347.30 772.13,332.11 838.62,265.67 998.92,110.56"/>
    </edge>
    <edge id="153190030" from="1658965310" to="1659041102" priority="12" type="highway.motorway_link" spreadType="center" shape="653.02,513.44 632.39,535.37 623.15,545.30 589.07,582.39 494.82,685.24 403.13,783.73">
        <lane id="153190030_0" index="0" speed="33.33" length="364.12" shape="650.28,516.35 632.39,535.37 623.15,545.30 589.07,582.39 494.82,685.24 403.13,783.73"/>
    </edge>
    <edge id="17098081" from="30397945" to="1659040831" priority="13" type="highway.motorway" spreadType="center" shape="664.71,463.94 698.14,428.42 706.23,420.11">
        <lane id="17098081_0" index="0" speed="33.33" length="60.08" shape="663.65,462.74 696.98,427.31 704.98,419.10"/>
        <lane id="17098081_1" index="1" speed="33.33" length="60.08" shape="665.98,464.93 699.30,429.53 707.27,421.33"/>
    </edge>
    <edge id="189597495" from="2001841184" to="J1" priority="13" type="highway.motorway" shape="995.84,634.05 1059.87,675.65 1156.04,734.15 1239.57,788.13">
        <lane id="189597495_0" index="0" speed="44.44" length="274.64" shape="1000.36,627.45 1064.13,668.88 1160.29,727.37 1232.55,774.07"/>
        <lane id="189597495_1" index="1" speed="44.44" length="274.64" shape="998.62,630.13 1062.43,671.59 1158.59,730.08 1230.81,776.75"/>
        <lane id="189597495_2" index="2" speed="44.44" length="274.64" shape="996.87,632.81 1060.72,674.30 1156.89,732.79 1229.07,779.44"/>
    </edge>
    <edge id="191842213" from="2024041878" to="1658939360" priority="13" type="highway.motorway" shape="1415.98,897.55 1661.41,1047.05 1848.14,1161.33 2012.58,1269.41 2121.87,1337.32">
        <lane id="191842213_0" index="0" speed="44.44" length="827.60" shape="1423.58,892.81 1665.58,1040.22 1852.43,1154.57 2016.89,1262.67 2125.95,1330.44"/>
        <lane id="191842213_1" index="1" speed="44.44" length="827.60" shape="1421.92,895.55 1663.91,1042.95 1850.71,1157.28 2015.17,1265.37 2124.26,1333.16"/>
        <lane id="191842213_2" index="2" speed="44.44" length="827.60" shape="1420.25,898.28 1662.24,1045.68 1849.00,1159.98 2013.44,1268.06 2122.57,1335.87"/>
    </edge>
    <edge id="201283198" from="1658965317" to="J2" priority="12" type="highway.motorway_link" shape="1104.12,689.39 1178.07,735.02 1188.34,741.89">
        <lane id="201283198_0" index="0" speed="19.44" length="113.98" acceleration="1" shape="1094.07,677.55 1180.67,730.98 1190.87,737.81"/>
        <lane id="201283198_1" index="1" speed="19.44" length="113.98" shape="1092.39,680.27 1178.94,733.67 1189.10,740.47"/>
    </edge>
    <edge id="201283198.145" from="J2" to="J3" priority="12" type="highway.motorway_link">
        <lane id="201283198.145_0" index="0" speed="33.33" length="12.16" shape="1191.11,737.97 1201.27,744.64"/>
        <lane id="201283198.145_1" index="1" speed="33.33" length="12.16" shape="1189.35,740.64 1199.52,747.32"/>
    </edge>
    <edge id="201283198.145.16" from="J3" to="J1" priority="12" type="highway.motorway_link" shape="1201.98,750.85 1234.16,772.00 1239.57,788.13">
        <lane id="201283198.145.16_0" index="0" speed="33.33" length="34.94" shape="1206.20,751.71 1235.40,770.90"/>
    </edge>
    <edge id="201285010" from="2112411743" to="1658965310" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="201285010_0" index="0" speed="33.33" length="45.34" shape="687.35,477.97 656.89,511.56"/>
        <lane id="201285010_1" index="1" speed="33.33" length="45.34" shape="684.98,475.82 654.52,509.41"/>
    </edge>
    <edge id="201285011" from="2112411742" to="1659040809" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="201285011_0" index="0" speed="33.33" length="61.22" shape="652.06,456.32 694.46,412.16"/>
        <lane id="201285011_1" index="1" speed="33.33" length="61.22" shape="654.37,458.54 696.77,414.38"/>
    </edge>
    <edge id="201963249" from="1658965289" to="1658965297" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="201963249_0" index="0" speed="33.33" length="51.52" acceleration="1" shape="765.39,398.52 729.13,435.12"/>
        <lane id="201963249_1" index="1" speed="33.33" length="51.52" shape="763.11,396.27 726.86,432.87"/>
    </edge>
    <edge id="201967353" from="2113031281" to="2112411742" priority="12" type="highway.motorway_link" spreadType="center">
        <lane id="201967353_0" index="0" speed="33.33" length="31.08" shape="630.41,479.05 651.85,456.54"/>
        <lane id="201967353_1" index="1" speed="33.33" length="31.08" shape="632.73,481.26 654.17,458.75"/>
    </edge>
    <edge id="35136848" from="1659040550" to="30397945" priority="13" type="highway.motorway" spreadType="center" shape="280.05,878.87 324.64,833.13 467.33,670.12 664.71,463.94">
        <lane id="35136848_0" index="0" speed="33.33" length="565.80" shape="278.90,877.75 323.46,832.04 466.15,669.04 663.45,462.94"/>
        <lane id="35136848_1" index="1" speed="33.33" length="565.80" shape="281.20,879.99 325.82,834.22 468.51,671.20 665.76,465.15"/>
    </edge>
    <edge id="4086683" from="21721178" to="1659041110" priority="13" type="highway.motorway" spreadType="center" shape="675.65,471.10 620.83,529.21 405.15,762.61 296.74,890.50">
        <lane id="4086683_0" index="0" speed="33.33" length="565.19" shape="676.71,472.30 622.00,530.30 406.35,763.67 297.96,891.53"/>
        <lane id="4086683_1" index="1" speed="33.33" length="565.19" shape="674.39,470.11 619.66,528.12 403.95,761.55 295.52,889.47"/>
    </edge>
    <edge id="4086685" from="1658965296" to="21721178" priority="13" type="highway.motorway" spreadType="center" shape="717.76,427.40 709.75,436.01 675.65,471.10">
        <lane id="4086685_0" index="0" speed="33.33" length="60.41" shape="718.84,428.59 710.91,437.11 676.90,472.11"/>
        <lane id="4086685_1" index="1" speed="33.33" length="60.41" shape="716.50,426.41 708.59,434.91 674.60,469.88"/>
    </edge>
    <edge id="E0" from="J1" to="2024041878" priority="-1" shape="1239.57,788.13 1325.17,841.44 1341.46,851.10 1415.98,897.55">
        <lane id="E0_0" index="0" speed="44.44" length="212.55" acceleration="1" shape="1237.87,773.88 1330.99,831.87 1347.28,841.53 1418.49,885.92"/>
        <lane id="E0_1" index="1" speed="44.44" length="212.55" acceleration="1" shape="1236.18,776.59 1329.33,834.60 1345.62,844.26 1416.80,888.63"/>
        <lane id="E0_2" index="2" speed="44.44" length="212.55" shape="1234.49,779.31 1327.66,837.34 1343.95,847.00 1415.11,891.35"/>
        <lane id="E0_3" index="3" speed="44.44" length="212.55" shape="1232.80,782.03 1326.00,840.07 1342.29,849.73 1413.41,894.06"/>
    </edge>

    <tlLogic id="J2" type="static" programID="0" offset="0">
        <phase duration="2"  state="yy"/>
        <phase duration="10000" state="rr"/>
        <phase duration="2"  state="yy"/>
        <phase duration="10000" state="gg"/>
    </tlLogic>

    <junction id="1285389396" type="dead_end" x="272.55" y="199.05" incLanes="145354804_0" intLanes="" shape="271.67,200.39 273.43,197.71"/>
    <junction id="1285390101" type="priority" x="613.69" y="499.17" incLanes="153190012_0 153189975_0" intLanes=":1285390101_0_0 :1285390101_1_0" shape="613.06,504.52 608.39,500.13 601.39,504.95 603.08,507.66 603.34,507.97 605.68,510.15">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1658939360" type="priority" x="2121.87" y="1337.32" incLanes="191842213_0 191842213_1 191842213_2" intLanes=":1658939360_0_0 :1658939360_0_1 :1658939360_0_2" shape="2119.68,1341.60 2124.48,1333.29 2126.80,1329.08 2121.73,1337.23">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="1658939377" type="priority" x="2132.97" y="1343.74" incLanes="153177809_0 153177809_1 153177809_2" intLanes=":1658939377_0_0 :1658939377_0_1 :1658939377_0_2" shape="2130.84,1348.05 2135.39,1339.59 2135.23,1339.50 2130.42,1347.81">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="1658965247" type="dead_end" x="1142.81" y="12.65" incLanes="" intLanes="" shape="1140.67,10.27 1144.95,15.03"/>
    <junction id="1658965271" type="dead_end" x="1037.46" y="128.11" incLanes="" intLanes="" shape="1027.55,135.63 1029.79,137.91 1029.96,138.06 1032.52,139.98"/>
    <junction id="1658965281" type="dead_end" x="535.71" y="337.09" incLanes="" intLanes="" shape="535.71,337.09 540.84,328.98"/>
    <junction id="1658965289" type="priority" x="763.50" y="398.15" incLanes="153180757_0 145354802_0" intLanes=":1658965289_0_0 :1658965289_1_0" shape="771.69,396.81 770.61,393.48 768.32,391.16 761.98,395.14 766.52,399.65">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1658965296" type="priority" x="717.76" y="427.40" incLanes="153180750_0 153180750_1" intLanes=":1658965296_0_0 :1658965296_0_1" shape="720.14,429.55 715.57,425.06 715.33,425.32 720.01,429.68">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1658965297" type="priority" x="727.89" y="434.10" incLanes="201963249_0 201963249_1" intLanes=":1658965297_0_0 :1658965297_0_1" shape="730.27,436.25 725.72,431.74 725.50,431.97 730.08,436.44">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1658965305" type="priority" x="777.49" y="477.56" incLanes="153180756_0 153180756_1" intLanes=":1658965305_0_0 :1658965305_1_0" shape="790.39,485.58 792.08,482.87 792.15,482.73 792.11,479.15 779.49,475.03 776.09,480.46">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1658965310" type="priority" x="653.02" y="513.44" incLanes="201285010_0 201285010_1" intLanes=":1658965310_0_0" shape="658.07,512.63 653.33,508.33 649.12,515.25 651.45,517.44">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="1658965317" type="priority" x="1104.12" y="689.39" incLanes="153180751_0 153180753_0" intLanes=":1658965317_0_0 :1658965317_1_0" shape="1091.55,681.63 1094.91,676.18 1090.80,672.80 1088.64,675.15 1088.49,675.35 1086.73,678.03">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1659040550" type="dead_end" x="280.05" y="878.87" incLanes="" intLanes="" shape="282.34,881.10 277.76,876.64"/>
    <junction id="1659040645" type="dead_end" x="1133.59" y="0.00" incLanes="153189949_0 153189949_1" intLanes="" shape="1131.39,-2.32 1135.79,2.32"/>
    <junction id="1659040654" type="dead_end" x="998.92" y="110.56" incLanes="153190025_0" intLanes="" shape="997.81,109.41 1000.03,111.71"/>
    <junction id="1659040662" type="dead_end" x="299.74" y="166.29" incLanes="" intLanes="" shape="298.89,167.64 300.59,164.94"/>
    <junction id="1659040788" type="priority" x="716.62" y="391.36" incLanes="153189984_0 153189984_1" intLanes=":1659040788_0_0 :1659040788_1_0" shape="723.71,386.40 721.42,384.16 720.85,383.81 717.82,382.79 715.38,388.03 720.00,392.45">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1659040809" type="priority" x="695.72" y="413.16" incLanes="201285011_0 201285011_1" intLanes=":1659040809_0_0 :1659040809_0_1" shape="698.13,415.27 693.51,410.84 693.31,411.05 697.92,415.48">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1659040831" type="priority" x="706.23" y="420.11" incLanes="17098081_0 17098081_1" intLanes=":1659040831_0_0 :1659040831_0_1" shape="708.63,422.23 704.04,417.77 703.83,417.99 708.42,422.45">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1659040835" type="priority" x="674.11" y="411.27" incLanes="153189955_0 153190017_0" intLanes=":1659040835_0_0 :1659040835_1_0" shape="670.95,413.02 674.46,407.67 670.49,403.08 667.60,404.97 665.78,407.72">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="1659040839" type="dead_end" x="599.99" y="412.07" incLanes="" intLanes="" shape="590.99,404.76 589.33,407.50 589.15,407.94 588.44,411.05"/>
    <junction id="1659041102" type="dead_end" x="403.13" y="783.73" incLanes="153190030_0" intLanes="" shape="404.30,784.82 401.96,782.64"/>
    <junction id="1659041103" type="dead_end" x="353.52" y="779.32" incLanes="" intLanes="" shape="354.69,780.41 352.35,778.23"/>
    <junction id="1659041110" type="dead_end" x="296.74" y="890.50" incLanes="4086683_0 4086683_1" intLanes="" shape="299.18,892.57 294.30,888.43"/>
    <junction id="2001841184" type="priority" x="995.84" y="634.05" incLanes="145354574_0 145354574_1 145354574_2" intLanes=":2001841184_0_0 :2001841184_0_1 :2001841184_0_2" shape="996.00,634.16 1001.23,626.10 1001.10,626.02 995.68,633.94">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="2024041878" type="priority" x="1415.98" y="897.55" incLanes="E0_0 E0_1 E0_2 E0_3" intLanes=":2024041878_0_0 :2024041878_0_1 :2024041878_0_2" shape="1419.42,899.65 1424.42,891.45 1419.34,884.56 1412.57,895.42">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="2055321499" type="dead_end" x="2986.43" y="1606.94" incLanes="153177820_0 153177820_1 153177820_2" intLanes="" shape="2986.76,1602.15 2986.10,1611.73"/>
    <junction id="2112411742" type="priority" x="653.11" y="457.54" incLanes="201967353_0 201967353_1" intLanes=":2112411742_0_0 :2112411742_0_1" shape="655.52,459.65 650.91,455.22 650.69,455.44 655.32,459.86">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="2112411743" type="priority" x="686.24" y="476.81" incLanes="153180754_0 153180754_1" intLanes=":2112411743_0_0 :2112411743_0_1" shape="688.61,478.96 684.03,474.49 683.79,474.75 688.53,479.05">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="2113031281" type="priority" x="631.47" y="480.26" incLanes="153189987_0 153189987_1" intLanes=":2113031281_0_0 :2113031281_0_1" shape="633.89,482.36 629.26,477.95 629.04,478.18 633.70,482.56">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="21721178" type="priority" x="675.65" y="471.10" incLanes="4086685_0 4086685_1" intLanes=":21721178_0_0 :21721178_0_1" shape="678.05,473.23 673.46,468.77 673.22,469.01 677.88,473.40">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="30397945" type="priority" x="664.71" y="463.94" incLanes="35136848_0 35136848_1" intLanes=":30397945_0_0 :30397945_0_1" shape="667.14,466.03 662.48,461.64 662.30,461.83 666.92,466.26">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="J1" type="priority" x="1239.57" y="788.13" incLanes="201283198.145.16_0 189597495_0 189597495_1 189597495_2" intLanes=":J1_0_0 :J1_1_0 :J1_1_1 :J1_1_2" shape="1231.95,783.38 1238.72,772.52 1236.97,770.30 1233.56,771.61 1233.42,772.72 1228.21,780.79">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="J2" type="traffic_light" x="1188.34" y="741.89" incLanes="201283198_0 201283198_1" intLanes=":J2_0_0 :J2_0_1" shape="1188.48,741.98 1191.99,736.63 1191.76,736.48 1188.21,741.80">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="J3" type="zipper" x="1201.98" y="750.85" incLanes="201283198.145_0 201283198.145_1" intLanes=":J3_0_0 :J3_0_1" shape="1205.32,753.05 1207.08,750.37 1202.15,743.30 1198.64,748.65">
        <request index="0" response="10" foes="10" cont="0"/>
        <request index="1" response="01" foes="01" cont="0"/>
    </junction>

    <connection from="145354574" to="189597495" fromLane="0" toLane="0" via=":2001841184_0_0" dir="s" state="M"/>
    <connection from="145354574" to="189597495" fromLane="1" toLane="1" via=":2001841184_0_1" dir="s" state="M"/>
    <connection from="145354574" to="189597495" fromLane="2" toLane="2" via=":2001841184_0_2" dir="s" state="M"/>
    <connection from="145354802" to="201963249" fromLane="0" toLane="1" pass="1" via=":1658965289_1_0" dir="s" state="M"/>
    <connection from="153177809" to="153177820" fromLane="0" toLane="0" via=":1658939377_0_0" dir="s" state="M"/>
    <connection from="153177809" to="153177820" fromLane="1" toLane="1" via=":1658939377_0_1" dir="s" state="M"/>
    <connection from="153177809" to="153177820" fromLane="2" toLane="2" via=":1658939377_0_2" dir="s" state="M"/>
    <connection from="153180750" to="4086685" fromLane="0" toLane="0" via=":1658965296_0_0" dir="s" state="M"/>
    <connection from="153180750" to="4086685" fromLane="1" toLane="1" via=":1658965296_0_1" dir="s" state="M"/>
    <connection from="153180751" to="201283198" fromLane="0" toLane="0" pass="1" via=":1658965317_0_0" dir="s" state="M"/>
    <connection from="153180753" to="201283198" fromLane="0" toLane="1" pass="1" via=":1658965317_1_0" dir="s" state="M"/>
    <connection from="153180754" to="201285010" fromLane="0" toLane="0" via=":2112411743_0_0" dir="s" state="M"/>
    <connection from="153180754" to="201285010" fromLane="1" toLane="1" via=":2112411743_0_1" dir="s" state="M"/>
    <connection from="153180756" to="153180757" fromLane="0" toLane="0" pass="1" via=":1658965305_0_0" dir="R" state="M"/>
    <connection from="153180756" to="153180753" fromLane="1" toLane="0" pass="1" via=":1658965305_1_0" dir="s" state="M"/>
    <connection from="153180757" to="201963249" fromLane="0" toLane="0" pass="1" via=":1658965289_0_0" dir="s" state="M"/>
    <connection from="153189955" to="153180756" fromLane="0" toLane="0" pass="1" via=":1659040835_0_0" dir="s" state="M"/>
    <connection from="153189975" to="153189987" fromLane="0" toLane="1" pass="1" via=":1285390101_1_0" dir="s" state="M"/>
    <connection from="153189984" to="153189955" fromLane="0" toLane="0" pass="1" via=":1659040788_0_0" dir="R" state="M"/>
    <connection from="153189984" to="153190025" fromLane="1" toLane="0" pass="1" via=":1659040788_1_0" dir="s" state="M"/>
    <connection from="153189987" to="201967353" fromLane="0" toLane="0" via=":2113031281_0_0" dir="s" state="M"/>
    <connection from="153189987" to="201967353" fromLane="1" toLane="1" via=":2113031281_0_1" dir="s" state="M"/>
    <connection from="153190012" to="153189987" fromLane="0" toLane="0" pass="1" via=":1285390101_0_0" dir="s" state="M"/>
    <connection from="153190017" to="153180756" fromLane="0" toLane="1" pass="1" via=":1659040835_1_0" dir="s" state="M"/>
    <connection from="17098081" to="153189949" fromLane="0" toLane="0" via=":1659040831_0_0" dir="s" state="M"/>
    <connection from="17098081" to="153189949" fromLane="1" toLane="1" via=":1659040831_0_1" dir="s" state="M"/>
    <connection from="189597495" to="E0" fromLane="0" toLane="1" via=":J1_1_0" dir="s" state="M"/>
    <connection from="189597495" to="E0" fromLane="1" toLane="2" via=":J1_1_1" dir="s" state="M"/>
    <connection from="189597495" to="E0" fromLane="2" toLane="3" via=":J1_1_2" dir="s" state="M"/>
    <connection from="191842213" to="153177809" fromLane="0" toLane="0" via=":1658939360_0_0" dir="s" state="M"/>
    <connection from="191842213" to="153177809" fromLane="1" toLane="1" via=":1658939360_0_1" dir="s" state="M"/>
    <connection from="191842213" to="153177809" fromLane="2" toLane="2" via=":1658939360_0_2" dir="s" state="M"/>
    <connection from="201283198" to="201283198.145" fromLane="0" toLane="0" via=":J2_0_0" tl="J2" linkIndex="0" dir="s" state="O"/>
    <connection from="201283198" to="201283198.145" fromLane="1" toLane="1" via=":J2_0_1" tl="J2" linkIndex="1" dir="s" state="O"/>
    <connection from="201283198.145" to="201283198.145.16" fromLane="0" toLane="0" pass="1" keepClear="0" via=":J3_0_0" dir="s" state="M"/>
    <connection from="201283198.145" to="201283198.145.16" fromLane="1" toLane="0" via=":J3_0_1" dir="s" state="Z"/>
    <connection from="201283198.145.16" to="E0" fromLane="0" toLane="0" pass="1" via=":J1_0_0" dir="s" state="M"/>
    <connection from="201285010" to="153190030" fromLane="0" toLane="0" via=":1658965310_0_0" dir="s" state="M"/>
    <connection from="201285011" to="153189984" fromLane="0" toLane="0" via=":1659040809_0_0" dir="s" state="M"/>
    <connection from="201285011" to="153189984" fromLane="1" toLane="1" via=":1659040809_0_1" dir="s" state="M"/>
    <connection from="201963249" to="153180754" fromLane="0" toLane="0" via=":1658965297_0_0" dir="s" state="M"/>
    <connection from="201963249" to="153180754" fromLane="1" toLane="1" via=":1658965297_0_1" dir="s" state="M"/>
    <connection from="201967353" to="201285011" fromLane="0" toLane="0" via=":2112411742_0_0" dir="s" state="M"/>
    <connection from="201967353" to="201285011" fromLane="1" toLane="1" via=":2112411742_0_1" dir="s" state="M"/>
    <connection from="35136848" to="17098081" fromLane="0" toLane="0" via=":30397945_0_0" dir="s" state="M"/>
    <connection from="35136848" to="17098081" fromLane="1" toLane="1" via=":30397945_0_1" dir="s" state="M"/>
    <connection from="4086685" to="4086683" fromLane="0" toLane="0" via=":21721178_0_0" dir="s" state="M"/>
    <connection from="4086685" to="4086683" fromLane="1" toLane="1" via=":21721178_0_1" dir="s" state="M"/>
    <connection from="E0" to="191842213" fromLane="1" toLane="0" via=":2024041878_0_0" dir="s" state="M"/>
    <connection from="E0" to="191842213" fromLane="2" toLane="1" via=":2024041878_0_1" dir="s" state="M"/>
    <connection from="E0" to="191842213" fromLane="3" toLane="2" via=":2024041878_0_2" dir="s" state="M"/>

    <connection from=":1285390101_0" to="153189987" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1285390101_1" to="153189987" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":1658939360_0" to="153177809" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658939360_0" to="153177809" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1658939360_0" to="153177809" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":1658939377_0" to="153177820" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658939377_0" to="153177820" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1658939377_0" to="153177820" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":1658965289_0" to="201963249" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965289_1" to="201963249" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":1658965296_0" to="4086685" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965296_0" to="4086685" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1658965297_0" to="153180754" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965297_0" to="153180754" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1658965305_0" to="153180757" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":1658965305_1" to="153180753" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965310_0" to="153190030" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965317_0" to="201283198" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1658965317_1" to="201283198" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":1659040788_0" to="153189955" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":1659040788_1" to="153190025" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1659040809_0" to="153189984" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1659040809_0" to="153189984" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1659040831_0" to="153189949" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1659040831_0" to="153189949" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":1659040835_0" to="153180756" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1659040835_1" to="153180756" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":2001841184_0" to="189597495" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2001841184_0" to="189597495" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":2001841184_0" to="189597495" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":2024041878_0" to="191842213" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2024041878_0" to="191842213" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":2024041878_0" to="191842213" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":2112411742_0" to="201285011" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2112411742_0" to="201285011" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":2112411743_0" to="201285010" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2112411743_0" to="201285010" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":2113031281_0" to="201967353" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2113031281_0" to="201967353" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":21721178_0" to="4086683" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":21721178_0" to="4086683" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":30397945_0" to="17098081" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":30397945_0" to="17098081" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J1_0" to="E0" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_1" to="E0" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":J1_1" to="E0" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":J1_1" to="E0" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":J2_0" to="201283198.145" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_0" to="201283198.145" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J3_0" to="201283198.145.16" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_0" to="201283198.145.16" fromLane="1" toLane="0" dir="s" state="M"/>

</net>
