<?xml version='1.0' encoding='utf-8'?>
<scene>
    <obj>
        <obj_id>0</obj_id>
        <obj_name>random_urdf_459</obj_name>
        <obj_path>models/000/nontextured.ply</obj_path>
        <pos_in_world>-0.14523132 -0.06016723 0.50980517</pos_in_world>
        <ori_in_world>0.10622475 -0.62009692 0.71835908 0.29691133</ori_in_world>
    </obj>
    <obj>
        <obj_id>1</obj_id>
        <obj_name>random_urdf_518</obj_name>
        <obj_path>models/001/nontextured.ply</obj_path>
        <pos_in_world>-0.03660906 0.09042805 0.44351369</pos_in_world>
        <ori_in_world>0.28767200 -0.65989354 0.59521837 0.35707202</ori_in_world>
    </obj>
    <obj>
        <obj_id>2</obj_id>
        <obj_name>random_urdf_683</obj_name>
        <obj_path>models/002/nontextured.ply</obj_path>
        <pos_in_world>0.00913225 -0.08732270 0.55332366</pos_in_world>
        <ori_in_world>0.52871734 -0.15278958 -0.80287765 0.22913052</ori_in_world>
    </obj>
</scene>
