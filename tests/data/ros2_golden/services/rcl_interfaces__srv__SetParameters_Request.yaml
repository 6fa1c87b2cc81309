parameters:
- name: flag
  value:
    type: 1
    bool_value: true
    integer_value: 0
    double_value: 0.0
    string_value: ''
    byte_array_value: []
    bool_array_value: []
    integer_array_value: []
    double_array_value: []
    string_array_value: []
- name: count
  value:
    type: 2
    bool_value: false
    integer_value: -7
    double_value: 0.0
    string_value: ''
    byte_array_value: []
    bool_array_value: []
    integer_array_value: []
    double_array_value: []
    string_array_value: []
- name: gain
  value:
    type: 3
    bool_value: false
    integer_value: 0
    double_value: 0.25
    string_value: ''
    byte_array_value: []
    bool_array_value: []
    integer_array_value: []
    double_array_value: []
    string_array_value: []
- name: label
  value:
    type: 4
    bool_value: false
    integer_value: 0
    double_value: 0.0
    string_value: cf1
    byte_array_value: []
    bool_array_value: []
    integer_array_value: []
    double_array_value: []
    string_array_value: []
